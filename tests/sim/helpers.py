"""A simulated world driven tick by tick with a fake clock, no sockets."""

from __future__ import annotations


from services.sim.config import SimConfig
from services.sim.drone import Reply
from services.sim.world import World

CLIENT = ("127.0.0.1", 40000)
DT = 0.02


class Clocked:
    def __init__(self, ids: list[str] | None = None, **config: object):
        self.now = 1000.0
        cfg = SimConfig(noise=False, **config)  # type: ignore[arg-type]
        self.world = World(ids or ["1"], cfg.world_params(), self.now)
        self.replies: list[tuple[str, str]] = []  # (drone id, text)

    def send(self, text: str, index: int = 0) -> list[str]:
        out = self.world.handle(index, text, CLIENT, self.now)
        self._keep(self.world.drones[index].id, out)
        return [r.text for r in out]

    def _keep(self, drone_id: str, replies: list[Reply]) -> None:
        self.replies += [(drone_id, r.text) for r in replies]

    def run(self, seconds: float) -> list[str]:
        """Step the world for `seconds`; return the replies of drone 0 that came meanwhile."""
        before = len(self.replies)
        for _ in range(int(round(seconds / DT))):
            self.now += DT
            for drone, reply in self.world.step(self.now):
                self._keep(drone.id, [reply])
        first = self.world.drones[0].id
        return [text for i, text in self.replies[before:] if i == first]

    def until_reply(self, text: str, limit: float = 30.0, index: int = 0) -> float:
        """Send `text`, run until drone `index` answers; return the elapsed simulated time."""
        drone_id = self.world.drones[index].id
        start = self.now
        got = self.send(text, index)
        assert got == [], f"{text}: immediate reply {got}"
        before = len(self.replies)
        while self.now - start < limit:
            self.run(DT)
            answers = [t for i, t in self.replies[before:] if i == drone_id]
            if answers:
                assert answers == ["ok"], f"{text}: {answers}"
                return self.now - start
        raise AssertionError(f"{text}: no reply within {limit} s")

    def truth(self, index: int = 0):
        return self.world.truths(self.now)[index]

    def airborne(self, index: int = 0) -> "Clocked":
        assert self.send("command", index) == ["ok"]
        self.until_reply("takeoff", index=index)
        return self



"""Fleet: the drones that are up, and one action run on many of them, in parallel or in sequence.

    with Fleet() as fleet:                     # every drone whose driver token is alive; tokens held
        fleet.parallel(lambda d: d.takeoff()).raise_for_errors()
        print(fleet[3].battery())
        results = fleet.sequential(lambda d: d.forward(50))
        for r in results.values(): print(r.drone_id, r.ok, r.error)

Every drone's outcome is reported: an action that raises on one drone does
not stop the others (unless `sequential(..., stop_on_error=True)`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Generic, TypeVar

from common import keys
from tello_twin.connection import Connection
from tello_twin.drone import Drone
from tello_twin.errors import TelloTwinError

T = TypeVar("T")


@dataclass(frozen=True)
class Result(Generic[T]):
    """One drone's outcome of an action: its return value, or the error it raised."""

    drone_id: str
    value: T | None = None
    error: BaseException | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


class FleetError(TelloTwinError):
    """An action failed on some drones; `results` has every drone's outcome."""

    def __init__(self, results: Results[object]):
        self.results = results
        failed = {i: r.error for i, r in results.items() if not r.ok}
        super().__init__(",".join(failed), None, "; ".join(f"{i}: {e}" for i, e in failed.items()))


class Results(dict[str, Result[T]]):
    """Each drone's Result, by id, in the fleet's order."""

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.values())

    @property
    def errors(self) -> dict[str, BaseException]:
        return {i: r.error for i, r in self.items() if r.error is not None}

    def values_by_id(self) -> dict[str, T | None]:
        return {i: r.value for i, r in self.items()}

    def raise_for_errors(self) -> Results[T]:
        if not self.ok:
            raise FleetError(self)  # type: ignore[arg-type]
        return self


def _run(drone: Drone, action: Callable[[Drone], T]) -> Result[T]:
    try:
        return Result(drone.id, action(drone))
    except Exception as exc:  # every drone's outcome is reported, whatever its action raised
        return Result(drone.id, error=exc)


class Fleet:
    """Drones by id: the ones given, or every drone a driver serves now (its liveliness token)."""

    def __init__(
        self,
        ids: Iterable[str | int] | None = None,
        zenoh: str | None = None,
        *,
        connection: Connection | None = None,
        timeout: float | None = None,
    ):
        if isinstance(ids, str):  # a str is iterable too: its characters would become drone ids
            raise TypeError(
                f"Fleet: give the ids as a list (Fleet([1, 2]), or Fleet(zenoh=...) for every drone up), "
                f"not the string {ids!r}"
            )
        self.connection = connection or Connection.shared(zenoh)
        chosen = [str(i) for i in ids] if ids is not None else self.connection.drivers_up()
        self._drones = {
            i: Drone(i, connection=self.connection, timeout=timeout) for i in map(keys.validate_id, chosen)
        }

    @property
    def ids(self) -> list[str]:
        return list(self._drones)

    def __getitem__(self, drone_id: str | int) -> Drone:
        try:
            return self._drones[str(drone_id)]
        except KeyError:
            raise KeyError(
                f"drone {drone_id} is not in this fleet ({', '.join(self.ids) or 'empty'})"
            ) from None

    def __iter__(self) -> Iterator[Drone]:
        return iter(self._drones.values())

    def __len__(self) -> int:
        return len(self._drones)

    def __contains__(self, drone_id: object) -> bool:
        return str(drone_id) in self._drones

    def parallel(self, action: Callable[[Drone], T]) -> Results[T]:
        """Run `action(drone)` on every drone at once; returns when all have ended."""
        if not self._drones:
            return Results()
        with ThreadPoolExecutor(max_workers=len(self._drones), thread_name_prefix="fleet") as pool:
            futures = [pool.submit(_run, d, action) for d in self]
            return Results((r.drone_id, r) for r in (f.result() for f in futures))

    def sequential(self, action: Callable[[Drone], T], stop_on_error: bool = False) -> Results[T]:
        """Run `action(drone)` on one drone after the other, in the fleet's order."""
        results: Results[T] = Results()
        for drone in self:
            result = _run(drone, action)
            results[drone.id] = result
            if stop_on_error and not result.ok:
                break
        return results

    def __enter__(self) -> Fleet:
        for drone in self:
            drone.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        for drone in self:
            drone.__exit__()

    def close(self) -> None:
        for drone in self:
            drone.close()

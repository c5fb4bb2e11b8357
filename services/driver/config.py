"""The driver's config section `[driver]`: pacing, timeouts, fail-safe timers, addresses."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from common import addressing
from common.config import ConfigError
from services.driver.guard import GuardParams
from services.driver.limits import Limits

WILDCARD = "0.0.0.0"


@dataclass(frozen=True)
class DroneAddress:
    """Where one drone is and which local address the driver uses for it."""

    drone_ip: str
    drone_port: int
    local_ip: str
    state_port: int
    interface: str | None = None  # every socket of the drone bound to this device (SO_BINDTODEVICE)


class StationDrone(BaseModel):
    """One `[[driver.drones]]` entry: a Tello EDU in station mode, at its own address on a shared network."""

    model_config = ConfigDict(extra="forbid")  # a typo in an entry must not pass

    id: str = Field(min_length=1, max_length=64)
    address: str  # the drone's IPv4 address; it listens on drone_port and sends state to state_port
    local_ip: str | None = None  # the driver's address for it (default: the scheme's, or the wildcard)

    @field_validator("address", "local_ip")
    @classmethod
    def _ipv4(cls, v: str | None) -> str | None:
        if v is not None:
            ipaddress.IPv4Address(v)
        return v


class GuardConfig(BaseModel):
    """`[driver.guard]`: the guard's tuning (services/driver/guard.py); it is on when `map` is set."""

    model_config = ConfigDict(extra="forbid")

    margin_m: float = Field(0.3, ge=0.0, le=5.0)
    separation_m: float = Field(1.0, ge=0.0, le=20.0)
    lookahead_s: float = Field(1.0, gt=0.0, le=10.0)
    pose_max_age_s: float = Field(0.5, gt=0.0, le=10.0)
    stale_policy: Literal["refuse", "warn"] = "refuse"
    rc_speed_mps: float = Field(1.0, gt=0.0, le=20.0)
    rc_vertical_mps: float = Field(0.8, gt=0.0, le=20.0)
    takeoff_height_m: float = Field(0.8, gt=0.0, le=5.0)
    outside_hover_s: float = Field(2.0, ge=0.0, le=60.0)
    max_speed_mps: float = Field(1.0, gt=0.0, le=20.0)
    pose_lag_s: float = Field(0.2, ge=0.0, le=5.0)

    def params(self) -> GuardParams:
        return GuardParams(**self.model_dump())


class DriverConfig(Limits):
    """`[driver]` in a TOML/JSON config file; command-line flags override single keys.

    The safety fields are `Limits`' (inherited): the core takes this section as its limits.
    """

    tick_s: float = Field(0.01, ge=0.001, le=0.1)
    router_check_s: float = Field(0.5, gt=0.0, le=10.0)
    # One address: the base of the drone scheme (default 127.0.1.1; --real: the drone itself).
    # One per drone: station mode, each drone at its own address (as `drones` does).
    drone_ip: list[str] | None = None
    drones: list[StationDrone] | None = None  # station mode: each drone's id and address
    drone_port: int = Field(addressing.TELLO_CMD_PORT, ge=1, le=65535)
    local_ip: list[str] | None = None  # one base address, or one address per drone
    state_port: int = Field(addressing.TELLO_STATE_PORT, ge=1, le=65535)
    video_port: int = Field(addressing.TELLO_VIDEO_PORT, ge=1, le=65535)  # camera stream, same local ip
    interface: list[str] | None = None  # one network interface per drone, in the order of the ids
    real: bool = False
    map: str | None = None  # GeoJSON map (docs/map.md): turns the guard on
    guard: GuardConfig = GuardConfig()

    @field_validator("interface", "drone_ip", mode="before")
    @classmethod
    def _one_or_list(cls, v: object) -> object:
        return [v] if isinstance(v, str) else v

    @field_validator("drone_ip", "local_ip")
    @classmethod
    def _ipv4s(cls, v: list[str] | None) -> list[str] | None:
        for ip in v or []:
            ipaddress.IPv4Address(ip)
        return v

    def addresses(self, ids: list[str]) -> dict[str, DroneAddress]:
        """Each drone's addresses: the loopback scheme by default, the real Tello with `real`."""
        if self.interface is not None:
            return self._behind_interfaces(ids)
        if self.drones is not None or len(self.drone_ip or []) > 1:
            return _no_port_twice(self._station(ids))
        numbers = addressing.drone_numbers(ids)
        locals_ = self.local_ip or []
        out: dict[str, DroneAddress] = {}
        for k, drone_id in enumerate(ids):
            n = numbers[drone_id]
            if self.real:
                drone_ip = self._base() or addressing.REAL_TELLO_IP
                if len(locals_) == len(ids):
                    local = locals_[k]
                elif not locals_ and len(ids) == 1:
                    local = WILDCARD  # one real drone on the machine's one Wi-Fi adapter
                else:
                    raise ConfigError(f"--real with {len(ids)} drones needs one --local-ip per drone")
            else:
                drone_ip = addressing.drone_address(self._base() or addressing.SIM_BASE_IP, n)
                if len(locals_) == len(ids) and len(ids) > 1:
                    local = locals_[k]
                elif len(locals_) <= 1:
                    local = addressing.drone_address(locals_[0] if locals_ else addressing.DRIVER_BASE_IP, n)
                else:
                    raise ConfigError("--local-ip takes one base address, or one address per drone")
                for ip in (drone_ip, local):
                    if not addressing.is_loopback(ip):
                        raise ConfigError(f"{ip} is not a loopback address: use --real for a real drone")
            out[drone_id] = DroneAddress(drone_ip, self.drone_port, local, self.state_port)
        return out

    def _behind_interfaces(self, ids: list[str]) -> dict[str, DroneAddress]:
        """One interface per drone and every drone at one address, as plain Tellos are (192.168.10.1).

        The local address is shared too (each Tello's DHCP hands out the same
        one) unless one per drone is given: the device binding keeps them apart.
        """
        names = self.interface or []
        if len(names) != len(ids):
            raise ConfigError(
                f"--interface: {len(names)} name(s) for {len(ids)} drone(s); give one per drone"
            )
        try:
            addressing.check_interfaces(names)
        except ValueError as exc:
            raise ConfigError(f"--interface: {exc}") from None
        locals_ = self.local_ip or []
        if len(locals_) not in (0, 1, len(ids)):
            raise ConfigError(
                "--local-ip with --interface takes one address for every drone, or one per drone"
            )
        if self.real:
            drone_ip, default_local = self._base() or addressing.REAL_TELLO_IP, WILDCARD
        else:
            drone_ip, default_local = self._base() or addressing.SIM_BASE_IP, addressing.DRIVER_BASE_IP
        out: dict[str, DroneAddress] = {}
        for k, (drone_id, name) in enumerate(zip(ids, names)):
            local = locals_[k] if len(locals_) == len(ids) else locals_[0] if locals_ else default_local
            if not self.real:
                for ip in (drone_ip, local):
                    if not addressing.is_loopback(ip):
                        raise ConfigError(f"{ip} is not a loopback address: use --real for a real drone")
            out[drone_id] = DroneAddress(drone_ip, self.drone_port, local, self.state_port, name)
        return out

    def _base(self) -> str | None:
        return self.drone_ip[0] if self.drone_ip else None

    def _station(self, ids: list[str]) -> dict[str, DroneAddress]:
        """Station mode: every drone at its own address on one network, all on port 8889 / state 8890.

        A real Tello sends its state to port 8890 of the address that sent `command`, so two drones
        need two local addresses (aliases of the Wi-Fi adapter) unless only one drone flies.
        """
        if self.drones is not None:
            entries = {d.id: d for d in self.drones}
            missing = [i for i in ids if i not in entries]
            if missing:
                raise ConfigError(f"drone(s) {', '.join(missing)} have no [[driver.drones]] entry")
            given = [(entries[i].address, entries[i].local_ip) for i in ids]
        else:
            ips = self.drone_ip or []
            if len(ips) != len(ids):
                raise ConfigError(
                    f"--drone-ip: {len(ips)} addresses for {len(ids)} drone(s); give one per drone"
                )
            given = [(ip, None) for ip in ips]
        seen: dict[str, str] = {}
        for drone_id, (ip, _) in zip(ids, given):
            if ip in seen:
                raise ConfigError(
                    f"drones {seen[ip]} and {drone_id} share the address {ip}: in station mode each has its own"
                )
            seen[ip] = drone_id
        locals_ = self.local_ip or []
        if len(locals_) not in (0, 1, len(ids)):
            raise ConfigError("--local-ip takes one base address, or one address per drone")
        numbers = addressing.drone_numbers(ids)
        out: dict[str, DroneAddress] = {}
        for k, (drone_id, (ip, own_local)) in enumerate(zip(ids, given)):
            if own_local is not None:
                local = own_local
            elif len(locals_) == len(ids) and len(ids) > 1:
                local = locals_[k]
            elif self.real:
                local = locals_[0] if locals_ else WILDCARD
            else:
                local = addressing.drone_address(
                    locals_[0] if locals_ else addressing.DRIVER_BASE_IP, numbers[drone_id]
                )
            if not self.real:
                for addr in (ip, local):
                    if not addressing.is_loopback(addr):
                        raise ConfigError(f"{addr} is not a loopback address: use --real for a real drone")
            out[drone_id] = DroneAddress(ip, self.drone_port, local, self.state_port)
        return out


def _no_port_twice(addrs: dict[str, DroneAddress]) -> dict[str, DroneAddress]:
    """Refuse two drones whose state would come to one local port: the driver could not tell them apart."""
    owner: dict[tuple[str, int], str] = {}
    for drone_id, a in addrs.items():
        key = (a.local_ip, a.state_port)
        wildcard = (WILDCARD, a.state_port)
        clash = owner.get(key) or (owner.get(wildcard) if a.local_ip != WILDCARD else None)
        if clash is None and a.local_ip == WILDCARD:
            clash = next((d for (ip, port), d in owner.items() if port == a.state_port), None)
        if clash is not None:
            raise ConfigError(
                f"drones {clash} and {drone_id} would both receive state on {a.local_ip}:{a.state_port}:"
                " give one --local-ip per drone (an address of this machine each)"
            )
        owner[key] = drone_id
    return addrs

"""The driver's config section `[driver]`: pacing, timeouts, fail-safe timers, addresses."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass

from pydantic import Field, field_validator

from common import addressing
from common.config import ConfigError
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


class DriverConfig(Limits):
    """`[driver]` in a TOML/JSON config file; command-line flags override single keys.

    The safety fields are `Limits`' (inherited): the core takes this section as its limits.
    """

    tick_s: float = Field(0.01, ge=0.001, le=0.1)
    router_check_s: float = Field(0.5, gt=0.0, le=10.0)
    drone_ip: str | None = None  # base of the drone scheme (default 127.0.1.1; --real: the drone itself)
    drone_port: int = Field(addressing.TELLO_CMD_PORT, ge=1, le=65535)
    local_ip: list[str] | None = None  # one base address, or one address per drone
    state_port: int = Field(addressing.TELLO_STATE_PORT, ge=1, le=65535)
    video_port: int = Field(addressing.TELLO_VIDEO_PORT, ge=1, le=65535)  # camera stream, same local ip
    interface: list[str] | None = None  # one network interface per drone, in the order of the ids
    real: bool = False

    @field_validator("interface", mode="before")
    @classmethod
    def _one_or_list(cls, v: object) -> object:
        return [v] if isinstance(v, str) else v

    @field_validator("drone_ip")
    @classmethod
    def _ipv4(cls, v: str | None) -> str | None:
        if v is not None:
            ipaddress.IPv4Address(v)
        return v

    @field_validator("local_ip")
    @classmethod
    def _ipv4_list(cls, v: list[str] | None) -> list[str] | None:
        for ip in v or []:
            ipaddress.IPv4Address(ip)
        return v

    def addresses(self, ids: list[str]) -> dict[str, DroneAddress]:
        """Each drone's addresses: the loopback scheme by default, the real Tello with `real`."""
        if self.interface is not None:
            return self._behind_interfaces(ids)
        numbers = addressing.drone_numbers(ids)
        locals_ = self.local_ip or []
        out: dict[str, DroneAddress] = {}
        for k, drone_id in enumerate(ids):
            n = numbers[drone_id]
            if self.real:
                drone_ip = self.drone_ip or addressing.REAL_TELLO_IP
                if len(locals_) == len(ids):
                    local = locals_[k]
                elif not locals_ and len(ids) == 1:
                    local = WILDCARD  # one real drone on the machine's one Wi-Fi adapter
                else:
                    raise ConfigError(f"--real with {len(ids)} drones needs one --local-ip per drone")
            else:
                drone_ip = addressing.drone_address(self.drone_ip or addressing.SIM_BASE_IP, n)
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
            drone_ip, default_local = self.drone_ip or addressing.REAL_TELLO_IP, WILDCARD
        else:
            drone_ip, default_local = self.drone_ip or addressing.SIM_BASE_IP, addressing.DRIVER_BASE_IP
        out: dict[str, DroneAddress] = {}
        for k, (drone_id, name) in enumerate(zip(ids, names)):
            local = locals_[k] if len(locals_) == len(ids) else locals_[0] if locals_ else default_local
            if not self.real:
                for ip in (drone_ip, local):
                    if not addressing.is_loopback(ip):
                        raise ConfigError(f"{ip} is not a loopback address: use --real for a real drone")
            out[drone_id] = DroneAddress(drone_ip, self.drone_port, local, self.state_port, name)
        return out

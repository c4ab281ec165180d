"""The MAVLink client's errors: one class per way a vehicle can let the ground station down.

Each carries the STATUSTEXTs the vehicle sent meanwhile ("PreArm: ...", "Flight mode change failed"), because
that is usually the only place the reason is written.
"""

from __future__ import annotations


class MavlinkError(RuntimeError):
    """Base of the client's errors; ``statustexts`` holds what the vehicle said meanwhile."""

    def __init__(self, message: str, statustexts: list[str] | None = None) -> None:
        self.statustexts = list(statustexts or [])
        if self.statustexts:
            message = f"{message}; vehicle said: " + " | ".join(self.statustexts[-6:])
        super().__init__(message)


class ConnectionStringError(MavlinkError, ValueError):
    """The connection string is not one pymavlink understands."""


class ConnectionFailed(MavlinkError):
    """No autopilot heartbeat arrived (wrong port, wrong signing key, vehicle off)."""


class SigningError(MavlinkError, ValueError):
    """The signing key file is missing or malformed."""


class LinkLost(MavlinkError):
    """The vehicle stopped sending heartbeats."""


class NotReady(MavlinkError):
    """The vehicle did not become ready (fix, home, EKF) within the timeout."""


class ModeChangeRefused(MavlinkError):
    """The vehicle refused or did not confirm the mode change."""


class ArmingRefused(MavlinkError):
    """The vehicle refused to arm (PreArm checks) or did not confirm it."""


class TargetRejected(MavlinkError):
    """A position target cannot be sent now, or the vehicle ignored it."""

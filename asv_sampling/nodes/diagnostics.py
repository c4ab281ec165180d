"""/diagnostics for every node: one ``diagnostic_msgs/DiagnosticArray`` per second with the node's health.

Why one helper: rqt_robot_monitor, Foxglove and ``ros2 topic echo /diagnostics`` show fleet health only if every
node reports the same way: one ``DiagnosticStatus`` named after the node's fully-qualified name (``/boat0/planner``),
``hardware_id`` = the boat (or ``fleet``), a level (OK / WARN / ERROR / STALE), a one-line message, and key/value
pairs. A node gives a ``collect()`` function returning :class:`Health`; the helper does the rest.

The period runs on the steady wall clock, never on simulated time: health is for the operator, at ~1 Hz whatever
the mission's time_scale (and also while /clock is held at 0).

Usage::

    self.diag = Diagnostics(self, lambda: Health("ok", "running", {"samples": self.samples}), hardware_id="boat0")
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

TOPIC = "/diagnostics"
PERIOD = 1.0  # wall seconds
LEVELS = {"ok": 0, "warn": 1, "error": 2, "stale": 3}


@dataclass(frozen=True)
class Health:
    """One node's health now: level ('ok' | 'warn' | 'error' | 'stale'), message, key/value pairs."""

    level: str = "ok"
    message: str = ""
    values: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.level not in LEVELS:
            raise ValueError(f"diagnostic level must be one of {sorted(LEVELS)}, got {self.level!r}")


def _text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def boat_of(node: Any) -> str:
    """The hardware id: the boat namespace (``/boat0`` -> ``boat0``), else ``fleet``."""
    ns = node.get_namespace().strip("/")
    return ns.split("/")[0] if ns else "fleet"


class Diagnostics:
    """Publishes ``collect()`` on /diagnostics every ``period`` wall seconds (and on :meth:`publish_now`)."""

    def __init__(self, node: Any, collect: Callable[[], Health], *, period: float = PERIOD,
                 hardware_id: str | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType

        self.node = node
        self.collect = collect
        self.name = node.get_fully_qualified_name()
        self.hardware_id = hardware_id if hardware_id is not None else boat_of(node)
        self._Array = DiagnosticArray
        self.pub = node.create_publisher(DiagnosticArray, TOPIC, 10)
        self.timer = node.create_timer(period, self.publish_now, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def message(self) -> Any:
        """The DiagnosticArray for now (a failing collect() is itself reported, as ERROR)."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        try:
            h = self.collect()
        except Exception as exc:  # noqa: BLE001 - health reporting must not take the node down
            h = Health("error", f"diagnostics failed: {type(exc).__name__}: {exc}")
        status = DiagnosticStatus(
            level=bytes([LEVELS[h.level]]), name=self.name, message=h.message, hardware_id=self.hardware_id,
            values=[KeyValue(key=str(k), value=_text(v)) for k, v in h.values.items()],
        )
        arr = self._Array(status=[status])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        return arr

    def publish_now(self) -> None:
        from .params import publish_safely

        publish_safely(self.node, self.pub, self.message())

    def destroy(self) -> None:
        self.node.destroy_timer(self.timer)
        self.node.destroy_publisher(self.pub)

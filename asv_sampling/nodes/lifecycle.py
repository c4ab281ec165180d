"""ManagedNode: the small base every asv_sampling lifecycle node shares (``rclpy.lifecycle``, like nav2's servers).

Why lifecycle: an operator (or a manager, ``ros2 lifecycle set``) must be able to bring a fleet up in order,
hold a boat without killing its process and release its resources, and see each node's state. The transitions
mean the same in every node:

- ``configure``: load and validate (files, parameters); a bad input refuses the transition with a logged reason
  naming the file/field/value, and the node stays *unconfigured* (it does not exit);
- ``activate``: start the work (timers, publishing, planning);
- ``deactivate``: hold (stop the work, keep the loaded state; a boat stays where it is);
- ``cleanup``: release what configure loaded; ``shutdown`` holds and releases.

Parameters are declared in ``__init__`` (so ``ros2 param describe`` works while unconfigured). ``autostart``
(default true) self-transitions configure -> activate at start-up, so ``ros2 run`` and fleet_mission get a running
node as before; then a load error ends the node at once with exit 2 and its one-line reason (node_main), as a
plain node would. With ``autostart:=false`` the node waits, unconfigured, for ``ros2 lifecycle set <node>
configure``. Every ManagedNode publishes its health on /diagnostics (its lifecycle state included) at ~1 Hz.

Subclass hooks (all optional): ``load()`` (raise a domain error for bad input), ``start()``, ``hold()``,
``release()``, ``health() -> Health``. See the worked example in the module ``asv_sampling.nodes.sim_clock``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from .diagnostics import Diagnostics, Health
from .params import NodeStartError, ParamSpec, declare_specs

AUTOSTART = ParamSpec("autostart", True, "configure and activate at start-up (false: wait for `ros2 lifecycle "
                      "set <node> configure`)", read_only=True)

_PRIMARY = {1: "unconfigured", 2: "inactive", 3: "active", 4: "finalized"}


class LifecycleStartError(NodeStartError):
    """An autostart transition failed; the message is the refused transition's reason."""


class ManagedNode(LifecycleNode):
    """Lifecycle base: declares ``specs`` (+ autostart), maps transitions to load/start/hold/release, diagnostics."""

    def __init__(self, name: str, specs: Sequence[ParamSpec], *, domain_errors: tuple[type[BaseException], ...] = (),
                 **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.params: dict[str, Any] = declare_specs(self, (AUTOSTART, *specs), on_change=self.on_param)
        self._domain_errors = domain_errors
        self.refusal = ""  # why the last transition was refused ('' = none)
        self.diagnostics = Diagnostics(self, self._health)

    # --- hooks (override) -------------------------------------------------------------------------------------
    def load(self) -> None:
        """configure: load and validate; raise a domain error (or ValueError) naming the bad input."""

    def start(self) -> None:
        """activate: start the work."""

    def hold(self) -> None:
        """deactivate: stop the work, keep what was loaded."""

    def release(self) -> None:
        """cleanup / shutdown: release what load() made (must work after a partial load)."""

    def health(self) -> Health:
        """What /diagnostics says besides the lifecycle state."""
        return Health("ok", "")

    def on_param(self, name: str, value: Any) -> None:
        """An accepted run-time parameter change (after validation)."""
        self.params[name] = value

    # --- state --------------------------------------------------------------------------------------------------
    @property
    def lifecycle_state(self) -> str:
        return _PRIMARY.get(self._state_machine.current_state[0], self._state_machine.current_state[1])

    @property
    def active(self) -> bool:
        return self.lifecycle_state == "active"

    def autostart(self) -> None:
        """Call at the end of the subclass ``__init__``: configure + activate when ``autostart`` is true.

        A refused transition raises LifecycleStartError (node_main prints its reason, exit 2) instead of leaving a
        half-started process that nobody manages.
        """
        if not self.params["autostart"]:
            self.get_logger().info("unconfigured; waiting for `ros2 lifecycle set` (autostart false)")
            return
        for trigger, what in ((self.trigger_configure, "configure"), (self.trigger_activate, "activate")):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                raise LifecycleStartError(self.refusal or f"{what} failed")

    # --- transitions --------------------------------------------------------------------------------------------
    def _guard(self, what: str, fn: Any) -> TransitionCallbackReturn:
        """Run a hook: a domain/validation error refuses the transition with its reason (logged once)."""
        try:
            fn()
        except (*self._domain_errors, ValueError, OSError) as exc:
            self.refusal = f"{what} refused: {exc}"
            self.get_logger().error(self.refusal)
            return TransitionCallbackReturn.FAILURE
        self.refusal = ""
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = self._guard("configure", self.load)
        if result != TransitionCallbackReturn.SUCCESS:
            self.release()  # a partial load leaves nothing behind
        return result

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = self._guard("activate", self.start)
        if result == TransitionCallbackReturn.SUCCESS:
            super().on_activate(state)
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.hold()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if state.label == "active":
            self.hold()
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def close(self) -> None:
        """node_main's clean stop (SIGINT): hold and release as a shutdown would."""
        if self.active:
            self.hold()
        if self.lifecycle_state in ("active", "inactive"):
            self.release()

    def _health(self) -> Health:
        h = self.health() if self.lifecycle_state in ("active", "inactive") else Health("ok", "")
        state = self.lifecycle_state
        level = h.level
        if self.refusal:
            level = "error"
        elif state != "active" and level == "ok":
            level = "warn"  # not working: an operator should see it
        message = self.refusal or (f"{state}: {h.message}" if h.message else state)
        return Health(level, message, {"lifecycle": state, **dict(h.values)})

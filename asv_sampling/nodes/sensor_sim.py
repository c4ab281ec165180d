"""sensor_sim: a boat's simulated sensor, publishing the truth field's value (plus noise) at the boat's pose.

Why: in a rehearsal the planner plans on the prior, but what a boat *measures* must come from somewhere else,
or a wrong prior costs nothing. This node builds the truth field (``core.truth.truth_field``: a scoremap file,
``prior``, ``shifted:DX,DY``, ``perturbed:S`` or a paper distribution) on the geometry of the ``/scoremap`` it
receives, and for every pose of its boat publishes one measurement on ``sensor``.

Message: ``sensor_msgs/Temperature`` on ``/<boat>/sensor`` (reliable, depth 10). It is the standard scalar
message with both things a measurement record needs: ``header.stamp`` = the time of the pose measured at (so
a consumer can refuse stale values and a bag replays them in order) and ``variance`` = noise_std**2 (0 = unknown);
``temperature`` carries the measured value in the truth field's units (water temperature is the common ASV
case; for other quantities the field name is a misnomer, the units are the truth file's). ``header.frame_id``
is ``map``. No message is sent for a pose off the grid or on land. Noise is keyed on (seed, boat, cell): reruns
give the same values. The ``sensor`` publisher is created once the first truth field is built, so a publisher
in the graph means readings will follow every pose (the mission recorder waits for it before starting the clock:
at x20 a boat's first sample lasts a fraction of a wall second). /diagnostics: the truth field and the count of
readings published (WARN while there is no truth field yet).
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node

from . import topics
from .diagnostics import Diagnostics, Health
from .params import ParamSpec, declare_specs, node_main, non_negative, non_negative_int, publish_safely

NAME = "sensor_sim"
SUMMARY = "Publish a simulated measurement (sensor_msgs/Temperature) of a truth field at each pose of the boat."

SPECS = (
    ParamSpec("boat_index", 0, "this boat's index (noise stream)", non_negative_int, read_only=True),
    ParamSpec("seed", 0, "noise and generated-truth seed", non_negative_int, read_only=True),
    ParamSpec("truth", "prior", "truth field: a scoremap file, 'prior', 'shifted:DX,DY' (metres), 'perturbed:S' "
              "(0..1) or a paper distribution (gauss_a, gauss_b, reef, diffusion, diffusion_trimmed)", read_only=True),
    ParamSpec("noise_std", 0.0, "standard deviation of the Gaussian measurement noise (truth units)", non_negative,
              read_only=True),
)


class SensorSim(Node):
    """Truth field on the received scoremap's geometry; one measurement per pose."""

    def __init__(self) -> None:
        super().__init__(NAME)
        self.p = declare_specs(self, SPECS)
        from asv_sampling.core.truth import check_truth_spec

        check_truth_spec(str(self.p["truth"]))  # TruthError -> node_main prints it, exit 2
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import Temperature
        from std_msgs.msg import Float64MultiArray

        self._Temperature = Temperature
        self.sensor: Any = None
        self.published = 0
        self.pub: Any = None  # created with the first truth field (see the module docstring)
        self.create_subscription(Float64MultiArray, topics.SCOREMAP, self._on_scoremap, topics.latched_qos())
        self.create_subscription(PoseStamped, topics.POSE, self._on_pose, topics.pose_qos())
        self.diagnostics = Diagnostics(self, self._health)
        self.get_logger().info(f"sensor_sim boat {self.p['boat_index']}: truth {self.p['truth']!r}, "
                               f"noise_std {self.p['noise_std']}; waiting for {topics.SCOREMAP}")

    def _health(self) -> Health:
        """/diagnostics: which truth field is measured and how many readings went out."""
        if self.sensor is None:
            return Health("warn", f"waiting for {topics.SCOREMAP} to build the truth field {self.p['truth']!r}")
        return Health("ok", f"measuring {self.sensor.truth.source}", {"readings": self.published,
                                                                 "noise_std": float(self.p["noise_std"])})

    def _on_scoremap(self, msg: Any) -> None:
        from asv_sampling.core.grid import GridError
        from asv_sampling.core.truth import TruthSensor, truth_field
        from asv_sampling.nodes.conversions import ScoremapMessageError, msg_to_grid

        try:
            prior, version = msg_to_grid(msg)
            truth = truth_field(prior, str(self.p["truth"]), seed=int(self.p["seed"]))
        except (ScoremapMessageError, GridError, OSError) as exc:
            self.get_logger().error(f"scoremap refused, keeping the last truth field: {exc}")
            return
        self.sensor = TruthSensor(truth, noise_std=float(self.p["noise_std"]), seed=int(self.p["seed"]),
                                  boat_index=int(self.p["boat_index"]))
        if self.pub is None:
            self.pub = self.create_publisher(self._Temperature, topics.SENSOR, topics.sensor_qos())
        self.get_logger().info(f"truth field {truth.source} on scoremap version {version} ({prior.shape[0]}x{prior.shape[1]})")

    def _on_pose(self, msg: Any) -> None:
        if self.sensor is None or msg.header.frame_id not in ("map", ""):
            return
        value = self.sensor.measure(float(msg.pose.position.x), float(msg.pose.position.y))
        if value is None:
            return
        out = self._Temperature()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = "map"
        out.temperature = value
        out.variance = float(self.p["noise_std"]) ** 2
        if publish_safely(self, self.pub, out):
            self.published += 1


def main(argv: list[str] | None = None) -> int:
    from asv_sampling.core.grid import GridError

    return node_main(argv, NAME, SUMMARY, SPECS, SensorSim, (GridError,))


if __name__ == "__main__":
    raise SystemExit(main())

"""FleetParticipant: a process's one participant on the fleet's DDS domain, beside its local node.

Why a second rclpy context in the same process: a computer's nodes stay on its own domain (LOCALHOST, never on the
radio); exactly one participant per computer joins the fleet domain (docs/DEPLOY.md: discovery, not the data,
fills a 20 kbit/s link, and its cost grows with the participants on the radio). The radio node of a boat and the
shore station relay between the two. rcl reads the discovery range and static peers at ``rclpy.init`` and Fast DDS
reads ``ROS_DISCOVERY_SERVER`` when the context's first node makes the participant, so they are set in this
process's environment just for that moment and put back afterwards. The radio profile
(``FASTRTPS_DEFAULT_PROFILES_FILE``, ``FASTDDS_BUILTIN_TRANSPORTS``) is the process's from its start (Fast DDS loads
profiles once per process), as ``fleet/network.fleet_process_env`` sets it, with the fleet side's domain and
discovery (:meth:`FleetParticipant.from_env`). It must be the process's first participant: Fast DDS numbers the
participants of a process 0, 1, ... whatever their domain, and the radio profile probes only participant 0 of each
peer (one fleet participant per computer: the cheapest discovery measured), so a node made first would take id 0.
The fleet node offers no parameter services, no type description service and no rosout: fewer endpoints to
announce over the radio (each costs a reliable discovery message to every other computer at start-up).

The fleet node is spun from a timer of the local node (:meth:`FleetParticipant.spin_some`), so every callback of
both runs on one thread.
"""

from __future__ import annotations

import os
from typing import Any

_DISCOVERY_VARS = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER", "ROS_LOCALHOST_ONLY")
SPIN_BATCH = 20  # callbacks handled per spin_some call at most


class FleetParticipant:
    """A node named ``name`` on domain ``domain_id`` with unicast discovery: ``static_peers`` ('a;b;c', range
    SUBNET) or ``discovery_server`` ('ip:port;...', a Fast DDS discovery server client)."""

    def __init__(self, name: str, domain_id: int, static_peers: str = "", discovery_server: str = "") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        saved = {k: os.environ.get(k) for k in _DISCOVERY_VARS}
        try:
            for k in _DISCOVERY_VARS:
                os.environ.pop(k, None)
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
            if static_peers:
                os.environ["ROS_STATIC_PEERS"] = static_peers
            if discovery_server:
                os.environ["ROS_DISCOVERY_SERVER"] = discovery_server
            self.context = Context()
            rclpy.init(args=[], context=self.context, domain_id=int(domain_id),
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node: Any = Node(name, context=self.context, start_parameter_services=False, enable_rosout=False,
                                  parameter_overrides=[Parameter("start_type_description_service", value=False)])
            # (the participant is made here, with the environment above)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._description = f"fleet domain {domain_id} (" + (
            f"discovery server {discovery_server}" if discovery_server else
            f"static peers {static_peers}" if static_peers else "multicast discovery") + ")"

    @classmethod
    def from_env(cls) -> FleetParticipant:
        """The fleet participant of this process's environment (``ASV_FLEET_DOMAIN_ID``, ``ASV_FLEET_STATIC_PEERS``,
        ``ASV_FLEET_DISCOVERY_SERVER``, ``ASV_FLEET_NODE``: ``fleet/network.fleet_process_env``)."""
        from .params import NodeStartError

        domain = os.environ.get("ASV_FLEET_DOMAIN_ID", "")
        if not domain.isdigit():
            raise NodeStartError("no fleet domain: ASV_FLEET_DOMAIN_ID is not set (start it with fleet_mission --boat "
                                 "/ --shore or boat.launch.py / shore.launch.py, which set it from the fleet file)")
        return cls(os.environ.get("ASV_FLEET_NODE", "fleet_link"), int(domain),
                   os.environ.get("ASV_FLEET_STATIC_PEERS", ""), os.environ.get("ASV_FLEET_DISCOVERY_SERVER", ""))

    @property
    def description(self) -> str:
        return self._description

    def spin_some(self) -> None:
        """Handle what is ready on the fleet side (at most SPIN_BATCH callbacks), without waiting."""
        if not self.context.ok():
            return
        for _ in range(SPIN_BATCH):
            self.executor.spin_once(timeout_sec=0.0)

    def close(self) -> None:
        import rclpy

        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)

"""The fleet's network: the ``network:`` and ``start_at`` fields of the fleet file, and what they make of a process.

Why one place: every process of a boat must be set up the same way (one DDS domain of its own, LOCALHOST, never on
the radio), and exactly one per computer joins the fleet's domain with the radio profile; the same fleet file on
every computer gives every computer the same static peers. Modelled on clearpath_config's ``system`` section: one
declarative block, turned into environment variables here (docs/DEPLOY.md, section "Network settings")::

    network:
      fleet_domain_id: 42          # the radio nodes' domain: one participant per computer
      local_domain_id: 0           # every other process of a computer (an int, or {computer: id, ...})
      discovery: simple            # simple (static peers) | server (Fast DDS discovery servers)
      hosts: {boat0: 10.42.0.10, boat1: 10.42.0.11, shore: 10.42.0.2}   # every boat; the shore optional
      servers: []                  # discovery: server -> [shore] or [{host: shore, port: 11811}]
      max_datagram: 1400           # bytes, below the radio's MTU (no IP fragmentation)
      announce_period: 5.0         # s: steady discovery cost ~ peers x 385 B / period
      lease: 30.0                  # s: a computer unheard this long is dropped (and found again when heard)
      peers_range: null            # fleet participants per address (null: counted from hosts)
      profile: null                # a Fast DDS XML profile instead of the generated one
      digest_period: 30.0          # s: a boat repeats its newest broadcast this often
      status_period: 10.0          # s (wall): a boat's status to the shore
      command_period: 2.0          # s: the shore repeats an unacknowledged command
      range_gate: false            # rehearsals: drop messages from farther than comm_range
      keys: null                   # key store (null: <fleet file stem>.keys beside the fleet file)
      linger: 10.0                 # s a finished boat keeps its radio up
    start_at: null                 # UTC start, "2025-06-01T08:00:00Z" (or epoch seconds): boats start then

Pure Python: no rclpy. ``fleet_env`` / ``local_env`` are the environments; :func:`radio_profile_xml` the XML.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import ipaddress
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .model import FleetConfig, NetworkConfig, field_error, key_store_path

DISCOVERY_MODES = ("simple", "server")
DISCOVERY_PORT = 11811  # the Fast DDS discovery server's default UDP port
MAX_DOMAIN_ID = 232  # Fast DDS maps larger ids to invalid UDP ports
SHORE = "shore"  # the shore station's computer name in ``hosts``
_KEYS = set(NetworkConfig.__dataclass_fields__) - {"local_domains"}


def fleet_id_of(data: bytes) -> str:
    """The fleet's identity: the first 16 hex digits of the SHA-256 of the fleet file's bytes."""
    return hashlib.sha256(data).hexdigest()[:16]


# --- reading ----------------------------------------------------------------------------------------------------
def _int(src: str, key: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise field_error(src, key, f"must be an integer in {lo}..{hi}, got {v!r}")
    return int(v)


def _seconds(src: str, key: str, v: Any, *, zero: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0 or (v == 0 and not zero):
        raise field_error(src, key, f"must be a number of seconds {'>= 0' if zero else '> 0'}, got {v!r}")
    return float(v)


def parse_network(src: str, raw: Any, boats: Sequence[str], src_dir: Path | None) -> NetworkConfig:
    """The ``network`` block (None: the defaults); FleetConfigError naming the field and value."""
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise field_error(src, "network", f"must be a mapping, got {type(raw).__name__} {raw!r}")
    unknown = sorted(set(map(str, raw)) - _KEYS)
    if unknown:
        raise field_error(src, "network", f"unknown field(s) {unknown}; known: {sorted(_KEYS)}")
    d = NetworkConfig()
    fleet_domain = _int(src, "network.fleet_domain_id", raw.get("fleet_domain_id", d.fleet_domain_id), 0,
                        MAX_DOMAIN_ID)
    local = raw.get("local_domain_id", d.local_domain_id)
    computers = [*boats, SHORE]
    if isinstance(local, Mapping):
        bad = sorted(set(map(str, local)) - set(computers))
        if bad:
            raise field_error(src, "network.local_domain_id", f"names no boat or the shore: {bad}")
        local_domains = {str(k): _int(src, f"network.local_domain_id.{k}", v, 0, MAX_DOMAIN_ID)
                         for k, v in local.items()}
        default_local = d.local_domain_id
    else:
        local_domains, default_local = {}, _int(src, "network.local_domain_id", local, 0, MAX_DOMAIN_ID)
    for c in computers:
        if local_domains.get(c, default_local) == fleet_domain:
            raise field_error(src, "network.local_domain_id", f"{c}'s local domain equals fleet_domain_id "
                              f"{fleet_domain}: the local nodes must stay off the radio's domain")
    discovery = raw.get("discovery", d.discovery)
    if discovery not in DISCOVERY_MODES:
        raise field_error(src, "network.discovery", f"must be one of {', '.join(DISCOVERY_MODES)}, got {discovery!r}")
    hosts = _hosts(src, raw.get("hosts") or {}, boats)
    servers = _servers(src, raw.get("servers") or [], hosts)
    if discovery == "server" and not servers:
        raise field_error(src, "network.servers", "discovery: server needs at least one server, e.g. [shore]")
    peers = raw.get("peers_range")
    profile = raw.get("profile")
    if profile is not None:
        if not isinstance(profile, str) or not profile:
            raise field_error(src, "network.profile", f"must be a Fast DDS XML file, got {profile!r}")
        profile = str((src_dir / profile) if src_dir and not Path(profile).is_absolute() else Path(profile))
    keys = raw.get("keys")
    if keys is not None:
        if not isinstance(keys, str) or not keys:
            raise field_error(src, "network.keys", f"must be a key store folder, got {keys!r}")
        keys = str((src_dir / keys) if src_dir and not Path(keys).is_absolute() else Path(keys))
    gate = raw.get("range_gate", d.range_gate)
    if not isinstance(gate, bool):
        raise field_error(src, "network.range_gate", f"must be true or false, got {gate!r}")
    announce = _seconds(src, "network.announce_period", raw.get("announce_period", d.announce_period))
    lease = _seconds(src, "network.lease", raw.get("lease", d.lease))
    if not announce < lease:
        raise field_error(src, "network.lease", f"must be longer than announce_period ({announce:g} s), got {lease:g}")
    return NetworkConfig(
        fleet_domain_id=fleet_domain, local_domain_id=default_local, local_domains=local_domains,
        discovery=discovery, hosts=hosts, servers=servers,
        max_datagram=_int(src, "network.max_datagram", raw.get("max_datagram", d.max_datagram), 576, 65500),
        announce_period=announce, lease=lease,
        peers_range=None if peers is None else _int(src, "network.peers_range", peers, 1, 120),
        profile=profile,
        digest_period=_seconds(src, "network.digest_period", raw.get("digest_period", d.digest_period), zero=True),
        status_period=_seconds(src, "network.status_period", raw.get("status_period", d.status_period)),
        command_period=_seconds(src, "network.command_period", raw.get("command_period", d.command_period)),
        range_gate=gate, keys=keys, linger=_seconds(src, "network.linger", raw.get("linger", d.linger), zero=True),
    )


def _hosts(src: str, raw: Any, boats: Sequence[str]) -> dict[str, str]:
    if not isinstance(raw, Mapping):
        raise field_error(src, "network.hosts", f"must map computer names to addresses, got {raw!r}")
    hosts = {}
    for name, addr in raw.items():
        if str(name) not in (*boats, SHORE):
            raise field_error(src, f"network.hosts.{name}", f"names no boat of the fleet ({', '.join(boats)}) "
                              f"nor {SHORE!r}")
        try:
            hosts[str(name)] = str(ipaddress.IPv4Address(str(addr)))
        except ValueError:
            raise field_error(src, f"network.hosts.{name}", f"must be an IPv4 address, got {addr!r}") from None
    missing = [b for b in boats if b not in hosts]
    if hosts and missing:
        raise field_error(src, "network.hosts", f"lists no address for {missing}: every boat is a static peer")
    return hosts


def _servers(src: str, raw: Any, hosts: Mapping[str, str]) -> tuple[tuple[str, int], ...]:
    if not isinstance(raw, Sequence) or isinstance(raw, str):
        raise field_error(src, "network.servers", f"must be a list of computers, got {raw!r}")
    out = []
    for i, item in enumerate(raw):
        host, port = (item.get("host"), item.get("port", DISCOVERY_PORT)) if isinstance(item, Mapping) else (item,
                                                                                                             DISCOVERY_PORT)
        if str(host) not in hosts:
            raise field_error(src, f"network.servers[{i}]", f"{host!r} has no address in network.hosts")
        out.append((str(host), _int(src, f"network.servers[{i}].port", port, 1, 65535)))
    return tuple(out)


def parse_start_at(src: str, raw: Any) -> float | None:
    """``start_at``: UTC as ISO 8601 with a zone ("2025-06-01T08:00:00Z") or epoch seconds -> epoch seconds."""
    if raw is None:
        return None
    if isinstance(raw, bool):
        raise field_error(src, "start_at", f"must be a UTC time, got {raw!r}")
    if isinstance(raw, int | float):
        if not math.isfinite(raw) or raw < 0:
            raise field_error(src, "start_at", f"must be UTC epoch seconds >= 0, got {raw!r}")
        return float(raw)
    when = raw
    if isinstance(raw, str):
        try:
            when = dt.datetime.fromisoformat(raw.strip().replace("Z", "+00:00"))
        except ValueError:
            raise field_error(src, "start_at", f"must be ISO 8601 UTC like 2025-06-01T08:00:00Z, got {raw!r}") from None
    if not isinstance(when, dt.datetime):
        raise field_error(src, "start_at", f"must be a UTC time, got {raw!r}")
    if when.tzinfo is None:
        raise field_error(src, "start_at", f"{raw!r} has no time zone: write UTC with a Z, e.g. 2025-06-01T08:00:00Z")
    return when.timestamp()


# --- what a process gets ----------------------------------------------------------------------------------------
UNSET = ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER", "ROS_LOCALHOST_ONLY", "FASTRTPS_DEFAULT_PROFILES_FILE")


def local_env(fleet: FleetConfig, computer: str) -> dict[str, str]:
    """The environment of every process of ``computer`` but its fleet participant: its own domain, LOCALHOST
    (so nothing of it ever goes over the radio). The variables in :data:`UNSET` must also be removed."""
    return {"ROS_DOMAIN_ID": str(fleet.network.local_domain(computer)), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def apply_env(base: Mapping[str, str], extra: Mapping[str, str]) -> dict[str, str]:
    """``base`` without :data:`UNSET`, then ``extra``: a boat's or the shore's process environment."""
    env = {k: v for k, v in base.items() if k not in UNSET}
    env.update(extra)
    return env


def fleet_settings(fleet: FleetConfig) -> dict[str, Any]:
    """The fleet participant's discovery, as parameters of the node that makes it (the radio node, the shore
    station): it sets them in its own environment just before it joins the fleet domain."""
    net = fleet.network
    servers = ";".join(f"{net.hosts[h]}:{p}" for h, p in net.servers) if net.discovery == "server" else ""
    peers = ";".join(dict.fromkeys(net.hosts.values())) if net.discovery == "simple" else ""
    return {"fleet_domain_id": net.fleet_domain_id, "static_peers": peers, "discovery_server": servers}


FLEET_ENV = ("ASV_FLEET_DOMAIN_ID", "ASV_FLEET_STATIC_PEERS", "ASV_FLEET_DISCOVERY_SERVER", "ASV_FLEET_NODE")


def fleet_process_env(fleet: FleetConfig, profile_path: str | Path, node_name: str) -> dict[str, str]:
    """What the fleet participant's process needs from its start: the radio profile and UDPv4 only (Fast DDS reads
    them at the process's first participant; shared memory would bypass the radio between processes of one
    computer), and the fleet side's domain and discovery (``nodes/fleet_context.FleetParticipant.from_env``).

    Why the environment and not parameters: the fleet participant must be the process's first (Fast DDS numbers
    participants per process, and the radio profile probes one participant id per peer), so it is made before the
    node that reads parameters."""
    s = fleet_settings(fleet)
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile_path), "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
            "ASV_FLEET_DOMAIN_ID": str(s["fleet_domain_id"]), "ASV_FLEET_STATIC_PEERS": s["static_peers"],
            "ASV_FLEET_DISCOVERY_SERVER": s["discovery_server"], "ASV_FLEET_NODE": node_name}


def peers_range(net: NetworkConfig) -> int | None:
    """Participants probed per static peer: ``peers_range``, else the most fleet computers sharing an address
    (1 on a real fleet: one fleet participant per computer; the shore and the boats on one test machine: more)."""
    if net.peers_range is not None:
        return net.peers_range
    if not net.hosts:
        return None
    addresses = list(net.hosts.values())
    return max(addresses.count(a) for a in addresses)


def radio_profile_xml(net: NetworkConfig) -> str:
    """The Fast DDS XML profile of the fleet participant (the ``lean`` mode of docs/DEPLOY.md's measurements):
    UDPv4 only, datagrams of at most ``max_datagram`` bytes, ``peers_range`` ports probed per peer, announcements
    every ``announce_period`` s and a ``lease`` s lease. It is the process's default profile, so it also applies
    to the radio node's local participant (rmw adds its shared memory and localhost transports there)."""
    pr = peers_range(net)
    peers = f"      <maxInitialPeersRange>{pr}</maxInitialPeersRange>\n" if pr is not None else ""

    def duration(s: float) -> str:
        sec, nsec = int(s), int(round((s - int(s)) * 1e9))
        return f"<sec>{sec}</sec><nanosec>{nsec}</nanosec>"

    return ('<?xml version="1.0" encoding="UTF-8" ?>\n'
            '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
            "  <transport_descriptors><transport_descriptor>\n"
            "      <transport_id>fleet_radio_udp</transport_id><type>UDPv4</type>\n"
            f"      <maxMessageSize>{net.max_datagram}</maxMessageSize>\n{peers}"
            "  </transport_descriptor></transport_descriptors>\n"
            '  <participant profile_name="fleet_radio" is_default_profile="true"><rtps>\n'
            "    <userTransports><transport_id>fleet_radio_udp</transport_id></userTransports>\n"
            "    <useBuiltinTransports>false</useBuiltinTransports>\n"
            "    <builtin><discovery_config>\n"
            f"      <leaseDuration>{duration(net.lease)}</leaseDuration>\n"
            f"      <leaseAnnouncement>{duration(net.announce_period)}</leaseAnnouncement>\n"
            "    </discovery_config></builtin>\n"
            "  </rtps></participant>\n"
            "</profiles>\n")


def write_profile(fleet: FleetConfig, folder: str | Path) -> Path:
    """The profile file a computer's fleet participant loads: ``network.profile`` if given, else the generated
    one written to ``folder/fleet_radio.xml``."""
    if fleet.network.profile:
        return Path(fleet.network.profile)
    path = Path(folder) / "fleet_radio.xml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(radio_profile_xml(fleet.network))
    return path


def fleet_key_store(fleet: FleetConfig) -> Path:
    """The fleet's key store: ``network.keys``, else ``<fleet file stem>.keys`` beside the fleet file (where
    ``fleet_keys init`` puts it; ``model.key_store_path``)."""
    return key_store_path(fleet.source, fleet.network.keys or None)


def discovery_server_argv(fleet: FleetConfig, computer: str, executable: str) -> list[list[str]]:
    """The Fast DDS discovery servers ``computer`` runs (``discovery: server``), as command lines."""
    net = fleet.network
    if net.discovery != "server":
        return []
    return [[executable, "-i", str(i), "-l", net.hosts[h], "-p", str(p)]
            for i, (h, p) in enumerate(net.servers) if h == computer]

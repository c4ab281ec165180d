"""A multi-host network on this one machine: a network namespace per host, joined by a bridge, with real faults.

Why: a fleet on the water is one computer per boat on a lossy, slow, partitioned radio. Network namespaces give
each "host" its own network stack, so DDS between them crosses a real link (veth -> bridge -> veth) where the
kernel applies the faults: loss by nftables (``numgen random mod 100 < P drop``), multicast dropped (nftables:
discovery must work by unicast), bandwidth by a ``tbf`` qdisc, and partitions by ``ip link set DEV down``. This
kernel has no ``netem`` (``tc qdisc add ... netem`` answers "Specified qdisc kind is unknown"), so there is no
delay or reorder fault.

Layout of one :class:`Testbed` (``tag`` = ``asvt<pid>``, so concurrent suites never share a name)::

    <tag>sw      the "switch": a namespace holding only bridge br0 and the hosts' switch-side veth ends p<i>
    <tag>-<host> one namespace per host: lo and eth0 = 10.231.0.<i + 2>/24 (the other end of p<i>)

Nothing is created in the root namespace: the veth pairs are made inside the switch namespace, so the host's own
network is never touched. Every namespace has its own address space, so testbeds running at the same time may
use the same 10.231.0.0/24. Faults are on the host's link, both directions: loss and the multicast drop by the nft
table ``bridge asvt`` in the switch (forward hook: ``iifname p<i>`` is what host i sends, ``oifname p<i>`` what it
receives), so the sender never learns of a drop (an nft drop in the host's own output chain would fail its
``sendto`` with EPERM, which no radio does), and multicast still loops back inside a host (one computer's
processes may find each other by multicast; only the radio drops it); the bridge floods multicast (no IGMP
snooping, like a radio); the rate limit by tbf on eth0
(egress) and on p<i> (the switch's egress towards the host); a partition sets p<i> down (the host's eth0 keeps its
address, like a boat whose radio is out of range). Each host's link is its own: a shared radio channel, where all
boats' traffic adds up against one capacity, is not modelled (docs/DEPLOY.md budgets for it).

Cleanup: :meth:`Testbed.close` (``with`` / try-finally) stops the processes it started and deletes its
namespaces (their veths, bridge, nft tables and qdiscs go with them); :func:`remove_stale` deletes namespaces of
earlier testbeds whose process is gone (a killed run), and runs before every new testbed.

Processes: :meth:`Testbed.popen` runs ``ip netns exec NS argv...`` (``ip`` execs the command, so the handle is the
command itself) in its own session. :func:`dds_env` makes the environment of a ROS child: the ROS wheels'
``LD_LIBRARY_PATH`` (``asv_sampling.procs.ros_env``), Fast DDS on UDPv4 only (shared memory would bypass the
link: the namespaces share /dev/shm), and unicast discovery: ``ROS_STATIC_PEERS`` (range ``SUBNET``: static
peers are added to the multicast announcements, which the link drops) or a Fast DDS discovery server
(``ROS_DISCOVERY_SERVER``, started by :meth:`Testbed.discovery_server`).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from asv_sampling.procs import stop_process

PREFIX = "asvt"
SUBNET = "10.231.0"  # /24 on every testbed's own bridge; the brief's private range is 10.231.0.0/16
FIRST_HOST = 2  # 10.231.0.2 is the first host
DEV = "eth0"
NFT_TABLE = "asvt"  # the bridge-family table in the switch namespace that makes the loss and multicast faults
COUNTERS = ("mcast_in", "mcast_out", "loss_in", "loss_out", "pass_in", "pass_out")
DISCOVERY_PORT = 11811  # the Fast DDS discovery server's default UDP port
TBF_BURST = 1600  # bytes: one full-size frame (tbf never passes a packet larger than its bucket)
TBF_LATENCY_MS = 2000  # how long a packet may wait in the radio's queue before tbf drops it


class NetnsUnavailable(RuntimeError):
    """Namespaces cannot be made here; the message says why (for a clear pytest skip)."""


def unavailable_reason() -> str | None:
    """Why this machine cannot run a testbed (None when it can): not root, no ``ip``, ``nft`` or ``tc``."""
    if os.geteuid() != 0:
        return "network namespaces need root (run as root, as CI does)"
    for tool, package in (("ip", "iproute2"), ("tc", "iproute2"), ("nft", "nftables")):
        if shutil.which(tool) is None:
            return f"`{tool}` not found (apt-get install -y {package})"
    probe = f"{PREFIX}{os.getpid()}-probe"  # named like a testbed host, so remove_stale finds it after a kill
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"cannot create a network namespace: {made.stderr.strip()}"
    try:
        nft = subprocess.run(["ip", "netns", "exec", probe, "nft", "add", "table", "bridge", NFT_TABLE],
                             capture_output=True, text=True)
        if nft.returncode != 0:
            return f"nftables does not work in a namespace: {nft.stderr.strip()}"
    finally:
        subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def _sh(*argv: str, check: bool = True, input: str | None = None) -> subprocess.CompletedProcess:
    res = subprocess.run(list(argv), capture_output=True, text=True, input=input, timeout=30)
    if check and res.returncode != 0:
        raise RuntimeError(f"`{' '.join(argv)}` failed ({res.returncode}): {res.stderr.strip()}")
    return res


def _namespaces() -> list[str]:
    out = _sh("ip", "-json", "netns", "list", check=False).stdout.strip()
    return [n["name"] for n in json.loads(out)] if out else []


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _kill_ns_processes(ns: str) -> None:
    """SIGKILL whatever still runs in namespace ``ns`` (a stale testbed's orphans): by pid, from ``ip netns pids``."""
    for pid in _sh("ip", "netns", "pids", ns, check=False).stdout.split():
        try:
            os.kill(int(pid), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass


def remove_stale() -> list[str]:
    """Delete the namespaces of testbeds whose owning process (the pid in the tag) is gone; returns their names."""
    gone = []
    for ns in _namespaces():
        m = re.match(rf"^{PREFIX}(\d+)(sw|-.+)$", ns)
        if m and not _pid_alive(int(m.group(1))):
            _kill_ns_processes(ns)
            _sh("ip", "netns", "del", ns, check=False)
            gone.append(ns)
    return gone


@dataclass
class Host:
    """One machine of the testbed and its fault state (what :meth:`Testbed._apply_nft` writes)."""

    name: str
    index: int
    ns: str
    address: str
    port: str  # the switch-side veth end
    loss_in: int = 0  # percent of the frames to the host dropped
    loss_out: int = 0  # percent of the frames from the host dropped
    multicast: bool = False  # False: every IPv4 multicast frame to or from the host is dropped
    rate_kbit: float | None = None
    partitioned: bool = False
    counted: dict[str, int] = field(default_factory=dict)  # nft counters carried over table rewrites


class Testbed:
    """N hosts on one bridge; see the module docstring. Use as a context manager (or call :meth:`close`)."""

    def __init__(self, hosts: Sequence[str], *, multicast: bool = False) -> None:
        reason = unavailable_reason()
        if reason:
            raise NetnsUnavailable(reason)
        if len(set(hosts)) != len(hosts) or not hosts:
            raise ValueError(f"host names must be unique and at least one: {list(hosts)!r}")
        for h in hosts:
            if not re.match(r"^[a-z][a-z0-9]{0,7}$", h):
                raise ValueError(f"host name {h!r}: 1-8 lowercase letters/digits, letter first")
        remove_stale()
        self.tag = f"{PREFIX}{os.getpid()}"
        self.switch = f"{self.tag}sw"
        self.hosts = {h: Host(h, i, f"{self.tag}-{h}", f"{SUBNET}.{FIRST_HOST + i}", f"p{i}", multicast=multicast)
                      for i, h in enumerate(hosts)}
        self.procs: list[subprocess.Popen] = []
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    # --- life cycle ------------------------------------------------------------------------------------------
    def _build(self) -> None:
        sw = self.switch
        _sh("ip", "netns", "add", sw)
        _sh("ip", "-n", sw, "link", "set", "lo", "up")
        _sh("ip", "-n", sw, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")  # flood, as a radio does
        _sh("ip", "-n", sw, "link", "set", "br0", "up")
        for h in self.hosts.values():
            _sh("ip", "netns", "add", h.ns)
            _sh("ip", "-n", sw, "link", "add", h.port, "type", "veth", "peer", "name", DEV, "netns", h.ns)
            _sh("ip", "-n", sw, "link", "set", h.port, "master", "br0", "up")
            _sh("ip", "-n", h.ns, "link", "set", "lo", "up")
            _sh("ip", "-n", h.ns, "addr", "add", f"{h.address}/24", "dev", DEV)
            _sh("ip", "-n", h.ns, "link", "set", DEV, "up")
            _sh("ip", "-n", h.ns, "route", "add", "224.0.0.0/4", "dev", DEV)  # DDS sends its multicast out eth0
        self._apply_nft()

    def __enter__(self) -> Testbed:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stop_processes(self) -> None:
        """Stop every process :meth:`popen` started (SIGINT, then harder), e.g. between the tests of one testbed."""
        for p in self.procs:  # all at once: each needs a moment to shut rclpy down
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in self.procs:
            stop_process(p, timeout=5.0)
        self.procs.clear()

    def close(self) -> None:
        """Stop every process started here, then delete every namespace (veths, bridge, nft, qdiscs with them)."""
        self.stop_processes()
        for ns in [h.ns for h in self.hosts.values()] + [self.switch]:
            if ns in _namespaces():
                _kill_ns_processes(ns)
                _sh("ip", "netns", "del", ns, check=False)

    # --- hosts and processes ---------------------------------------------------------------------------------
    def host(self, name: str) -> Host:
        try:
            return self.hosts[name]
        except KeyError:
            raise KeyError(f"no host {name!r} in this testbed ({list(self.hosts)})") from None

    def addresses(self, names: Sequence[str] | None = None) -> list[str]:
        return [self.host(n).address for n in (names if names is not None else self.hosts)]

    def popen(self, name: str, argv: Sequence[str], env: Mapping[str, str], **kwargs) -> subprocess.Popen:
        """``argv`` in host ``name``'s namespace, in its own session; stopped by :meth:`close` if still running."""
        p = subprocess.Popen(["ip", "netns", "exec", self.host(name).ns, *argv], env=dict(env),
                             start_new_session=True, **kwargs)
        self.procs.append(p)
        return p

    def run(self, name: str, argv: Sequence[str], timeout: float = 30.0) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", self.host(name).ns, *argv], capture_output=True, text=True,
                              timeout=timeout)

    def discovery_server(self, name: str, env: Mapping[str, str], server_id: int = 0,
                         stdout=subprocess.DEVNULL) -> subprocess.Popen:
        """A Fast DDS discovery server (``fast-discovery-server``, what ``fastdds discovery`` runs) on host ``name``,
        listening on its address, port :data:`DISCOVERY_PORT`."""
        exe = Path(sys.prefix) / "bin" / "fast-discovery-server"
        if not exe.exists():
            raise FileNotFoundError(f"{exe} not found: the ros_fastrtps wheel ships it (pip install the requirements)")
        argv = [str(exe), "-i", str(server_id), "-l", self.host(name).address, "-p", str(DISCOVERY_PORT)]
        return self.popen(name, argv, env, stdout=stdout, stderr=subprocess.STDOUT)

    # --- faults ----------------------------------------------------------------------------------------------
    def set_loss(self, name: str, percent: int, direction: str = "both") -> None:
        """Drop ``percent`` % of the frames on the host's link (``in``, ``out`` or ``both``), by nft numgen in the
        switch; a frame between two lossy hosts crosses both (at 20 % each way: 1 - 0.8^2 = 36 % lost)."""
        if not 0 <= int(percent) <= 100 or int(percent) != percent:
            raise ValueError(f"loss must be an integer percent in 0..100, got {percent!r}")
        if direction not in ("in", "out", "both"):
            raise ValueError(f"direction must be 'in', 'out' or 'both', got {direction!r}")
        h = self.host(name)
        if direction in ("in", "both"):
            h.loss_in = int(percent)
        if direction in ("out", "both"):
            h.loss_out = int(percent)
        self._apply_nft()

    def set_multicast(self, name: str, allowed: bool) -> None:
        h = self.host(name)
        h.multicast = bool(allowed)
        self._apply_nft()

    def set_rate(self, name: str, kbit: float | None, burst: int = TBF_BURST, latency_ms: int = TBF_LATENCY_MS) -> None:
        """Limit the host's link to ``kbit`` kbit/s each way (tbf on eth0 and on its switch port); None: unlimited.

        ``burst``: the bucket in bytes (>= the largest frame, or that frame never passes); ``latency_ms``: the
        longest a packet waits in the queue before it is dropped (the queue holds rate x latency bytes).
        """
        h = self.host(name)
        for ns, dev in ((h.ns, DEV), (self.switch, h.port)):
            _sh("ip", "netns", "exec", ns, "tc", "qdisc", "del", "dev", dev, "root", check=False)
            if kbit is not None:
                _sh("ip", "netns", "exec", ns, "tc", "qdisc", "add", "dev", dev, "root", "tbf", "rate", f"{kbit}kbit",
                    "burst", str(burst), "latency", f"{latency_ms}ms")
        h.rate_kbit = kbit

    def partition(self, name: str) -> None:
        """Cut the host off the bridge (its switch port down): nothing in or out until :meth:`heal`."""
        h = self.host(name)
        _sh("ip", "-n", self.switch, "link", "set", h.port, "down")
        h.partitioned = True

    def heal(self, name: str) -> None:
        h = self.host(name)
        _sh("ip", "-n", self.switch, "link", "set", h.port, "up")
        h.partitioned = False

    def clear_faults(self, name: str) -> None:
        """No loss, no rate limit, connected; multicast stays as the testbed was made."""
        h = self.host(name)
        h.loss_in = h.loss_out = 0
        self._apply_nft()
        if h.rate_kbit is not None:
            self.set_rate(name, None)
        if h.partitioned:
            self.heal(name)

    def _apply_nft(self) -> None:
        """Rewrite the switch's nft table from every host's fault state in one transaction (counters carried over).

        One chain, in this order: every host's send rules (``iifname``), then every host's receive rules
        (``oifname``), then the pass counters: a frame is dropped at most once and counted for the host whose rule
        dropped it, and ``pass_*`` count what was delivered. (One table per host would not do: the kernel runs
        tables of one hook in its own order, so a drop would be counted for whichever host's table came first.)
        """
        for h in self.hosts.values():
            for k, v in self._read_counters(h).items():
                h.counted[k] = h.counted.get(k, 0) + v

        def rules(h: Host, way: str) -> list[str]:
            match, loss = (f'iifname "{h.port}"', h.loss_out) if way == "out" else (f'oifname "{h.port}"', h.loss_in)
            return [f"{match} ip daddr 224.0.0.0/4 counter name mcast_{way}_{h.index} drop" if not h.multicast else "",
                    (f"{match} counter name loss_{way}_{h.index} drop" if loss >= 100 else
                     f"{match} numgen random mod 100 < {loss} counter name loss_{way}_{h.index} drop") if loss else ""]

        hosts = list(self.hosts.values())
        body = ([r for h in hosts for r in rules(h, "out")] + [r for h in hosts for r in rules(h, "in")]
                + [f'iifname "{h.port}" counter name pass_out_{h.index}' for h in hosts]
                + [f'oifname "{h.port}" counter name pass_in_{h.index}' for h in hosts])
        script = (f"table bridge {NFT_TABLE}\ndelete table bridge {NFT_TABLE}\ntable bridge {NFT_TABLE} {{\n"
                  + "".join(f"  counter {c}_{h.index} {{}}\n" for h in hosts for c in COUNTERS)
                  + "  chain forward {\n    type filter hook forward priority 0; policy accept;\n"
                  + "".join(f"    {r}\n" for r in body if r) + "  }\n}\n")
        _sh("ip", "netns", "exec", self.switch, "nft", "-f", "-", input=script)

    def _read_counters(self, h: Host) -> dict[str, int]:
        """The host's counters in the switch's table now (empty before the table exists)."""
        got = _sh("ip", "netns", "exec", self.switch, "nft", "-j", "list", "counters", "table", "bridge", NFT_TABLE,
                  check=False)
        res: dict[str, int] = {}
        if got.returncode != 0:
            return res
        suffix = f"_{h.index}"
        for item in json.loads(got.stdout)["nftables"]:
            c = item.get("counter")
            if c and c["name"].endswith(suffix) and c["name"][: -len(suffix)] in COUNTERS:
                name = c["name"][: -len(suffix)]
                res[f"{name}_packets"] = c["packets"]
                res[f"{name}_bytes"] = c["bytes"]
        return res

    # --- measurements ----------------------------------------------------------------------------------------
    def counters(self, name: str) -> dict[str, int]:
        """The host's nft counters since the testbed was made (``mcast_out_packets``, ``loss_in_packets``,
        ``pass_out_bytes`` ...: frames the host sent / was sent that the switch dropped or delivered, bytes from the IP
        header on) and its eth0 statistics (``tx_bytes``, ``rx_bytes``, ``tx_packets``, ``rx_packets``,
        ``tx_dropped``: frames with their Ethernet headers; the tbf queues' drops are in :meth:`qdisc_drops`)."""
        h = self.host(name)
        res = dict(h.counted)
        for k, v in self._read_counters(h).items():
            res[k] = res.get(k, 0) + v
        link = json.loads(_sh("ip", "-n", h.ns, "-json", "-s", "link", "show", DEV).stdout)[0]["stats64"]
        for way, key in (("rx", "rx"), ("tx", "tx")):
            res[f"{way}_bytes"] = link[key]["bytes"]
            res[f"{way}_packets"] = link[key]["packets"]
            res[f"{way}_dropped"] = link[key]["dropped"]
        return res

    def qdisc_drops(self, name: str) -> dict[str, int]:
        """Packets the tbf queues dropped (``out``: leaving the host, ``in``: towards it); 0 without a rate limit."""
        h = self.host(name)
        res = {}
        for way, ns, dev in (("out", h.ns, DEV), ("in", self.switch, h.port)):
            q = json.loads(_sh("ip", "netns", "exec", ns, "tc", "-json", "-s", "qdisc", "show", "dev", dev).stdout)
            res[way] = sum(int(x.get("drops", 0)) for x in q if x.get("kind") == "tbf")
        return res


def dds_env(base: Mapping[str, str], *, peers: Sequence[str] = (), server: str | None = None,
            discovery_range: str = "SUBNET", profile: str | Path | None = None) -> dict[str, str]:
    """The environment of a ROS child on a testbed host: ``base`` (from ``procs.ros_env``: LD_LIBRARY_PATH,
    ROS_DOMAIN_ID, ROS_LOG_DIR, HOME) plus Fast DDS on UDPv4 only and unicast discovery.

    ``peers``: ``ROS_STATIC_PEERS`` (the fleet's addresses; list the host's own too, so that several processes of
    one host find each other without multicast). ``server``: ``ROS_DISCOVERY_SERVER`` address (client of a Fast DDS
    discovery server on :data:`DISCOVERY_PORT`), instead of static peers. ``discovery_range``: SUBNET (static peers
    join the multicast announcements; the builtin UDPv4 transport, so FASTDDS_BUILTIN_TRANSPORTS holds) or
    LOCALHOST (rmw_fastrtps then installs its own shared-memory + UDPv4 transports and FASTDDS_BUILTIN_TRANSPORTS is
    not used: see docs/DEPLOY.md). ``profile``: a Fast DDS XML profiles file (``FASTRTPS_DEFAULT_PROFILES_FILE``),
    e.g. :func:`radio_profile`.
    """
    env = dict(base)
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_DISCOVERY_SERVER", None)
    if server is not None:
        env["ROS_DISCOVERY_SERVER"] = f"{server}:{DISCOVERY_PORT}"
    if peers:
        env["ROS_STATIC_PEERS"] = ";".join(peers)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if profile is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return env


def radio_profile(path: str | Path, *, max_message_size: int | None = 1400, peers_range: int | None = None,
                  announcement_s: int | None = None, lease_s: int | None = None) -> Path:
    """Write a Fast DDS XML profile for a radio link (the default profile of every participant that loads it:
    :func:`dds_env` ``profile=``); returns the path. Each setting left None keeps Fast DDS's default.

    - ``max_message_size``: the UDPv4 transport's largest datagram (default 65500). Why: Fast DDS packs many
      samples (a reliable writer's repairs, discovery data) into one datagram; above the MTU the kernel fragments
      it and the loss of any fragment loses all of it, so at 20 % frame loss a backlog of repairs never gets
      through. 1400 keeps every datagram in one frame.
    - ``peers_range``: participants probed per static peer (``maxInitialPeersRange``, default 4 on the builtin
      transport): each announcement goes to that many ports of every peer.
    - ``announcement_s`` / ``lease_s``: how often a participant announces itself (default 3 s) and after how long
      unheard its peers drop it (default 20 s).
    """
    if (announcement_s is None) != (lease_s is None) or (announcement_s is not None and not 0 < announcement_s < lease_s):
        raise ValueError(f"give both announcement_s and lease_s, 0 < announcement < lease: {announcement_s}, {lease_s}")
    udp = "".join(f"      <{tag}>{v}</{tag}>\n" for tag, v in (("maxMessageSize", max_message_size),
                                                               ("maxInitialPeersRange", peers_range)) if v is not None)
    lease = (f"    <builtin><discovery_config>\n      <leaseDuration><sec>{lease_s}</sec></leaseDuration>\n"
             f"      <leaseAnnouncement><sec>{announcement_s}</sec></leaseAnnouncement>\n"
             "    </discovery_config></builtin>\n") if lease_s is not None else ""
    path = Path(path)
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
        "  <transport_descriptors><transport_descriptor>\n"
        f"      <transport_id>radio_udp</transport_id><type>UDPv4</type>\n{udp}"
        "  </transport_descriptor></transport_descriptors>\n"
        '  <participant profile_name="fleet_radio" is_default_profile="true"><rtps>\n'
        "    <userTransports><transport_id>radio_udp</transport_id></userTransports>\n"
        "    <useBuiltinTransports>false</useBuiltinTransports>\n"
        f"{lease}"
        "  </rtps></participant>\n"
        "</profiles>\n")
    return path


def module_fixtures(hosts: Sequence[str]):
    """The two fixtures a namespace test module needs: ``testbed`` (one :class:`Testbed` of ``hosts`` for the module,
    skipped with the reason where namespaces cannot be made) and ``bed`` (it, every fault cleared and every process
    stopped after each test). Use: ``testbed, bed = netns.module_fixtures(HOSTS)`` at module level."""
    import pytest  # here, not at the top: benchmarks import this module without pytest

    @pytest.fixture(scope="module")
    def testbed():
        reason = unavailable_reason()
        if reason:
            pytest.skip(reason)
        with Testbed(hosts) as tb:
            yield tb

    @pytest.fixture
    def bed(testbed):
        yield testbed
        testbed.stop_processes()
        for h in hosts:
            testbed.clear_faults(h)

    return testbed, bed

"""A fleet on a real radio, as data: the network section, each computer's processes and environment, the launch
plans of boat.launch.py / shore.launch.py, the boat's bring-up sequence and the shore's view (no ROS graph)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET

import pytest
import yaml

from asv_sampling.core.fleet_link import ShoreView
from asv_sampling.fleet.boat_recorder import BoatRecords, BoatSequence, next_bag_path
from asv_sampling.fleet.launch_plan import (
    ON_EXIT_SHUTDOWN,
    LaunchArgumentError,
    boat_launch_entries,
    shore_launch_entries,
)
from asv_sampling.fleet.loading import fleet_from_dict, load_fleet
from asv_sampling.fleet.model import FleetConfigError
from asv_sampling.fleet.network import (
    apply_env,
    fleet_settings,
    local_env,
    parse_start_at,
    peers_range,
    radio_profile_xml,
)
from asv_sampling.fleet.processes import BOAT_RECORDER, build_boat_processes, build_shore_processes

NET = {"fleet_domain_id": 50, "local_domain_id": {"boat0": 51, "boat1": 52, "shore": 53},
       "hosts": {"boat0": "10.42.0.10", "boat1": "10.42.0.11", "shore": "10.42.0.2"}}


def _fleet(tmp_path, **extra):
    doc = {"n_boats": 2, "horizon": 10, "network": NET, "start_at": "2030-01-01T08:00:00Z", **extra}
    p = tmp_path / "fleet.yaml"
    p.write_text(yaml.safe_dump(doc))
    return load_fleet(p)


def test_the_network_section_and_start_at_are_read_and_checked(tmp_path):
    fleet = _fleet(tmp_path)
    net = fleet.network
    assert (net.fleet_domain_id, net.local_domain("boat1"), net.local_domain("shore")) == (50, 52, 53)
    assert fleet.start_at == 1893484800.0 and len(fleet.fleet_id) == 16
    assert fleet.fleet_id == _fleet(tmp_path).fleet_id  # the same file, the same identity on every computer
    assert fleet.fleet_id != _fleet(tmp_path, seed=1).fleet_id
    assert fleet_settings(fleet) == {"fleet_domain_id": 50, "static_peers": "10.42.0.10;10.42.0.11;10.42.0.2",
                                     "discovery_server": ""}
    assert local_env(fleet, "boat0") == {"ROS_DOMAIN_ID": "51", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env = apply_env({"ROS_STATIC_PEERS": "x", "HOME": "/h", "FASTRTPS_DEFAULT_PROFILES_FILE": "p"},
                    local_env(fleet, "boat0"))
    assert env == {"HOME": "/h", "ROS_DOMAIN_ID": "51", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert peers_range(net) == 1  # one fleet participant per computer
    assert peers_range(_fleet(tmp_path, network={**NET, "hosts": dict.fromkeys(NET["hosts"], "127.0.0.1")}).network) == 3
    server = _fleet(tmp_path, network={**NET, "discovery": "server", "servers": ["shore"]})
    assert fleet_settings(server)["discovery_server"] == "10.42.0.2:11811" and fleet_settings(server)["static_peers"] == ""
    assert fleet_from_dict({"n_boats": 1}).network.hosts == {} and fleet_from_dict({}).start_at is None
    assert parse_start_at("x", 12.5) == 12.5 and parse_start_at("x", "2030-01-01T09:00:00+01:00") == 1893484800.0


@pytest.mark.parametrize("net, needle", [
    ({"fleet_domain_id": 300}, "network.fleet_domain_id"),
    ({"local_domain_id": 42}, "local domain equals fleet_domain_id"),
    ({"local_domain_id": {"boat9": 1}}, "names no boat"),
    ({"hosts": {"boat0": "10.0.0.1"}}, "lists no address for ['boat1']"),
    ({"hosts": {"boat0": "10.0.0.1", "boat1": "ten"}}, "must be an IPv4 address"),
    ({"hosts": {"boat0": "10.0.0.1", "boat1": "10.0.0.2", "relay": "10.0.0.3"}}, "names no boat"),
    ({"discovery": "server"}, "needs at least one server"),
    ({"discovery": "mdns"}, "network.discovery"),
    ({"servers": ["shore"]}, "has no address"),
    ({"lease": 2.0}, "longer than announce_period"),
    ({"range_gate": "yes"}, "network.range_gate"),
    ({"colour": 1}, "unknown field"),
])
def test_bad_network_settings_name_the_field(net, needle):
    with pytest.raises(FleetConfigError, match="network") as exc:
        fleet_from_dict({"n_boats": 2, "network": net}, src="f.yaml")
    assert needle in str(exc.value) and "f.yaml" in str(exc.value)


@pytest.mark.parametrize("value, needle", [("08:00", "ISO 8601"), ("2030-01-01T08:00:00", "no time zone"),
                                           (-1, ">= 0"), (True, "UTC time")])
def test_bad_start_times_are_refused(value, needle):
    with pytest.raises(FleetConfigError, match="start_at") as exc:
        parse_start_at("f.yaml", value)
    assert needle in str(exc.value)


def test_the_radio_profile_is_the_measured_lean_profile(tmp_path):
    root = ET.fromstring(radio_profile_xml(_fleet(tmp_path).network))
    text = {el.tag.split("}")[1]: el.text for el in root.iter()}
    assert text["maxMessageSize"] == "1400" and text["maxInitialPeersRange"] == "1"
    assert text["type"] == "UDPv4" and text["useBuiltinTransports"] == "false"
    durations = [el for el in root.iter() if el.tag.endswith(("leaseDuration", "leaseAnnouncement"))]
    assert [d[0].text for d in durations] == ["30", "5"]


def test_a_boat_computer_runs_only_that_boats_nodes(tmp_path):
    fleet = _fleet(tmp_path, sim={"time_scale": 5.0})
    specs = build_boat_processes(fleet, "boat1", tmp_path / "b1", clock_offset=2.5)
    assert [s.name for s in specs] == ["scoremap_publisher", "sim_clock", "kinematic_sim", "planner", "boat_radio",
                                       BOAT_RECORDER]
    assert {s.namespace for s in specs} == {"", "/boat1"}  # nothing of boat0 here
    by = {s.name: s for s in specs}
    planner = by["planner"].parameters
    assert planner["autostart"] is False and planner["cumulative"] is True and planner["boat_index"] == 1
    assert planner["journal_path"] == str((tmp_path / "b1" / "journal" / "boat1.journal").resolve())
    assert planner["fleet_id"] == fleet.fleet_id and planner["wall_clock_offset"] == 2.5
    assert by["sim_clock"].parameters["autostart"] is False and by["sim_clock"].parameters["time_scale"] == 5.0
    radio = by["boat_radio"]
    assert radio.env["ASV_FLEET_STATIC_PEERS"] == "10.42.0.10;10.42.0.11;10.42.0.2" and radio.parameters["n_boats"] == 2
    assert radio.env["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4" and radio.env["ASV_FLEET_DOMAIN_ID"] == "50"
    assert radio.env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("fleet_radio.xml")
    assert by[BOAT_RECORDER].parameters["boat"] == "boat1" and by[BOAT_RECORDER].parameters["clock_offset"] == 2.5
    assert all(s.parameters.get("use_sim_time") is True for s in specs if s.name not in ("sim_clock", BOAT_RECORDER))
    real = build_boat_processes(_fleet(tmp_path, sim={"time_scale": 1.0}), 0, tmp_path / "b0")
    assert "sim_clock" not in [s.name for s in real]  # real boats: wall (GPS-disciplined) time, no /clock
    assert all(s.parameters.get("use_sim_time") in (False, None) for s in real)
    with pytest.raises(FleetConfigError, match="no boat 'boat7'"):
        build_boat_processes(fleet, "boat7", tmp_path)


def test_the_shore_runs_a_discovery_server_when_it_hosts_one(tmp_path):
    fleet = _fleet(tmp_path, network={**NET, "discovery": "server", "servers": [{"host": "shore", "port": 11900}]})
    specs = build_shore_processes(fleet, tmp_path / "sh")
    assert [s.name for s in specs] == ["discovery_server0", "shore_station"]
    assert specs[0].argv[-4:] == ("-l", "10.42.0.2", "-p", "11900") and not specs[0].ros
    assert specs[1].env["ASV_FLEET_DISCOVERY_SERVER"] == "10.42.0.2:11900" and specs[1].env["ASV_FLEET_STATIC_PEERS"] == ""
    assert [s.name for s in build_boat_processes(fleet, 0, tmp_path / "b0")][-1] == BOAT_RECORDER  # no server here


def test_boat_and_shore_launch_plans_are_fleet_missions_processes(tmp_path):
    fleet = _fleet(tmp_path)
    out = tmp_path / "b0"
    entries = boat_launch_entries({"fleet": fleet.source, "boat": "0", "out_dir": str(out)})
    env = {e["name"]: e.get("value") for e in entries if e["kind"] in ("set_env", "unset_env")}
    assert env["ROS_DOMAIN_ID"] == "51" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_STATIC_PEERS" in env and env["ROS_STATIC_PEERS"] is None  # unset: local nodes never on the radio
    nodes = [e for e in entries if e["kind"] == "node"]
    specs = build_boat_processes(fleet, 0, out)
    assert [e["node"]["executable"] for e in nodes] == [s.executable for s in specs]
    assert [e["on_exit"] for e in nodes] == [None] * (len(specs) - 1) + [ON_EXIT_SHUTDOWN]
    radio = next(e["node"] for e in nodes if e["node"]["executable"] == "boat_radio")
    assert radio["additional_env"]["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
    assert (out / "params" / "fleet_radio.xml").exists()
    shore = shore_launch_entries({"fleet": fleet.source, "out_dir": str(tmp_path / "sh")})
    assert [e["node"]["executable"] for e in shore if e["kind"] == "node"] == ["shore_station"]
    assert next(e for e in shore if e.get("name") == "ROS_DOMAIN_ID")["value"] == "53"
    for bad, needle in (({"boat": "0"}, "fleet:=FLEET.yaml is required"), ({"fleet": fleet.source}, "boat:=N"),
                        ({"fleet": fleet.source, "boat": "0", "colour": "x"}, "unknown launch argument"),
                        ({"fleet": fleet.source, "boat": "0", "clock_offset": "soon"}, "clock_offset")):
        with pytest.raises(LaunchArgumentError, match=needle):
            boat_launch_entries(bad)


def test_one_computer_mode_refuses_mission_overrides_in_one_line(tmp_path):
    fleet = _fleet(tmp_path)
    r = subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_mission", "--config", fleet.source, "--boat",
                        "0", "--horizon", "5"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--horizon cannot be used with --boat" in r.stderr
    r = subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_mission", "--config", fleet.source, "--boat",
                        "boat9"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no boat 'boat9'" in r.stderr


# --- the boat's bring-up sequence ---------------------------------------------------------------------------------
def _seq(**kw):
    args = {"lifecycle": ("/b/bridge", "/b/planner", "/sim_clock"), "held": ("/b/bridge", "/b/planner"),
            "start_at": 100.0, "time_limit": 50.0, "linger": 5.0, **kw}
    return BoatSequence(**args)


def _ready(seq, samples=0):
    seq.state.update(dict.fromkeys(seq.lifecycle, "inactive"))
    seq.planner = {"state": "paused", "map_version": 0, "samples": samples}


def test_a_boat_starts_at_start_at_without_the_shore_and_stops_at_the_end():
    seq = _seq()
    assert seq.step(0.0) is None and set(seq.wanted().values()) == {"inactive"}  # configure everything at once
    _ready(seq)
    assert seq.step(1.0) == "waiting" and seq.step(99.9) is None
    assert seq.step(100.0) == "running" and set(seq.wanted().values()) == {"active"}
    seq.planner = {**seq.planner, "state": "done"}
    assert seq.step(130.0) == "lingering" and seq.end_reason == "done"
    assert seq.wanted() == {"/b/bridge": "inactive", "/b/planner": "inactive", "/sim_clock": "active"}
    assert seq.step(134.9) is None and seq.step(135.0) == "over" and seq.exit_code == 0


def test_the_earlier_of_start_at_and_the_shores_start_wins_and_commands_hold_and_abort():
    seq = _seq()
    _ready(seq)
    seq.step(0.0)
    seq.command("start", 20.0, now=10.0)
    assert seq.step(19.0) is None and seq.step(20.0) == "running"
    seq.command("pause", None, now=21.0)
    assert seq.step(21.0) == "paused" and seq.wanted()["/b/planner"] == "inactive"
    assert seq.wanted()["/sim_clock"] == "active"  # a held boat's clock and radio run on
    seq.command("resume", None, now=22.0)
    assert seq.step(22.0) == "running"
    seq.command("abort", None, now=23.0)
    assert seq.step(23.0) == "lingering" and seq.end_reason == "aborted" and seq.exit_code == 1
    assert set(seq.wanted().values()) == {"inactive"}
    late = _seq()
    _ready(late)
    late.step(0.0)
    assert late.step(80.0) is None and late.step(150.0 + 1) == "running"  # booted after start_at: starts at once
    assert late.step(150.0 + 52) == "lingering" and late.end_reason == "time_limit"


def test_a_restarted_boat_resumes_at_once_and_keeps_its_hold(tmp_path):
    seq = _seq(start_at=None)
    seq.restore({"paused": True, "aborted": False, "command_at": None})
    _ready(seq, samples=12)  # its journal holds samples: it was under way
    assert seq.step(0.0) == "paused" and seq.resumed
    records = BoatRecords(tmp_path, clock=lambda: 7.0)
    records.status({"state": "running"})
    records.save_phase(seq.to_dict())
    assert json.loads((tmp_path / "status.jsonl").read_text()) == {"wall": 7.0, "status": {"state": "running"}}
    assert records.load_phase()["paused"] is True
    assert next_bag_path(tmp_path).name == "0"
    (tmp_path / "bag" / "0").mkdir()
    assert next_bag_path(tmp_path).name == "1"
    records.close()
    assert _seq(start_at=None).start_time() is None  # no start_at and no shore: it waits


def test_the_shore_view_knows_who_is_silent_and_when_everyone_ended():
    view = ShoreView(("boat0", "boat1"), silence=10.0)
    assert view.health("boat0", 0.0) == ("stale", "never heard") and not view.finished
    view.hear({"name": "boat0", "phase": "running", "samples": 3, "horizon": 9}, 100.0)
    assert view.hear({"name": "boat7"}, 100.0) is None
    assert view.health("boat0", 105.0)[0] == "ok" and view.health("boat0", 111.0)[0] == "stale"
    view.hear({"name": "boat1", "phase": "done"}, 101.0)
    view.hear({"name": "boat0", "phase": "aborted"}, 102.0)
    assert view.finished and view.health("boat0", 102.0)[0] == "error"
    assert "boat1 done" in view.line(103.0)


# --- a fleet on one machine, each boat a computer of its own (no namespaces: every link is loopback) --------------
def deploy_fleet(folder, n_boats: int, fleet_domain: int, local_domains: dict, hosts: dict, **extra):
    """A fleet file for a rehearsal of a deployment, and its key store (fleet_keys init): the returned path."""
    from asv_sampling.core.auth import KeyStore
    from asv_sampling.paths import share_path

    doc = {"field": str(share_path("config", "fields", "demo_bay.npz")), "n_boats": n_boats, "horizon": 20,
           "seed": 3, "start": "dock", "dock": [20, 35], "time_limit": 240, "planner": {"method": "coordinated"},
           "comms": {"comm_period": 5, "comm_range": 0.2}, "sim": {"time_scale": 10.0},
           "network": {"fleet_domain_id": fleet_domain, "local_domain_id": local_domains, "hosts": hosts,
                       "digest_period": 10.0, "status_period": 2.0, "command_period": 1.0, "linger": 2.0}}
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(doc.get(k), dict):
            doc[k] = {**doc[k], **v}
        else:
            doc[k] = v
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "fleet.yaml"
    path.write_text(yaml.safe_dump(doc))
    KeyStore(folder / "fleet.keys").init([f"boat{i}" for i in range(n_boats)])
    return path


def mission_argv(fleet_file, *args) -> list[str]:
    return [sys.executable, "-m", "asv_sampling.cli.fleet_mission", "--config", str(fleet_file), *map(str, args)]


def journal_samples(folder, boat: str) -> list:
    from asv_sampling.core.journal import read_journal

    path = folder / "journal" / f"{boat}.journal"
    if not path.exists():
        return []
    state, _ = read_journal(path)
    return state.samples if state is not None else []


def simulated(fleet_file, loss: float = 0.0):
    """simulate_team of the fleet file, with the broadcasts the boats send (cumulative)."""
    from asv_sampling.core.policy import load_theta
    from asv_sampling.core.scoremaps import load_scoremap
    from asv_sampling.core.team import simulate_team

    doc = yaml.safe_load(fleet_file.read_text())
    return simulate_team(load_scoremap(doc["field"]), doc["planner"]["method"], doc["n_boats"], doc["horizon"],
                         [tuple(doc["dock"])], seed=doc["seed"], policy=load_theta(None),
                         comm_range=doc["comms"]["comm_range"], comm_period=doc["comms"]["comm_period"],
                         cumulative=True, loss=loss)


ROGUE = textwrap.dedent("""
    # someone else on the fleet's network: captures a boat's broadcast and replays it once superseded, and sends
    # well-formed visits claiming the best cells, unsigned and under a key of its own
    import sys, time
    from std_msgs.msg import UInt8MultiArray
    from asv_sampling.core.auth import seal
    from asv_sampling.core.comms import encode_visits
    from asv_sampling.nodes import topics
    from asv_sampling.nodes.conversions import bytes_msg, msg_bytes
    from asv_sampling.nodes.fleet_context import FleetParticipant

    fleet = FleetParticipant.from_env()
    qos = topics.fleet_visits_qos(4)
    pub = fleet.node.create_publisher(UInt8MultiArray, topics.FLEET_VISITS, qos)
    heard = []
    fleet.node.create_subscription(UInt8MultiArray, topics.FLEET_VISITS, lambda m: heard.append(msg_bytes(m)), qos)
    end = time.monotonic() + float(sys.argv[1])
    old = None
    while old is None and time.monotonic() < end:  # a message superseded by a newer one of the same boat
        fleet.spin_some()
        time.sleep(0.02)
        old = next((m for i, m in enumerate(heard) if any(n[2] == m[2] for n in heard[i + 1:])), None)
    if old is None:
        sys.exit("heard no two broadcasts of one boat")
    best = [(r, c) for r in range(15, 26) for c in range(30, 41)]
    forged = seal(encode_visits(old[2], 900, best), key=bytes(32), key_id=0, sender=old[2], counter=2**62)
    plain = encode_visits(old[2], 901, best)
    for _ in range(12):
        for m in (old, forged, plain):
            pub.publish(bytes_msg(m))
        fleet.spin_some()
        time.sleep(0.25)
    print(f"replayed and forged as boat{old[2]}", flush=True)
""")


def domains_beside(fleet_domain: int, n: int) -> list[int]:
    """``n`` ids of this suite's block other than ``fleet_domain`` (each computer's local domain)."""
    from rosharness import DOMAIN_SPAN, domain_base

    base = domain_base()
    span = DOMAIN_SPAN - 1
    return [base + (fleet_domain - base + 1 + i) % span for i in range(n)]


@pytest.mark.timeout(240)
def test_two_boats_and_a_shore_on_one_machine_reproduce_the_simulator_through_a_pause(ros_env, ros_domain_id,
                                                                                       tmp_path):
    """Each boat its own bring-up (fleet_mission --boat), the shore's signed start and a pause / resume of boat1
    through its services: both boats finish on the simulator's paths (coordinated boats follow their team model;
    a pause within the silence allowance changes no decision), every record is where DEPLOY.md says."""
    import rclpy
    from rclpy.context import Context
    from std_srvs.srv import Trigger

    from asv_sampling.fleet.bag import read_bag
    from asv_sampling.procs import stop_process

    local = dict(zip(("boat0", "boat1", "shore"), domains_beside(ros_domain_id, 3), strict=True))
    fleet = deploy_fleet(tmp_path, 2, ros_domain_id, local, dict.fromkeys(local, "127.0.0.1"))
    env = {**ros_env, "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
    procs = {f"boat{i}": subprocess.Popen(mission_argv(fleet, "--boat", i, "--out", tmp_path / f"boat{i}",
                                                       "--clock-offset", 2.0 * i), env=env, cwd=tmp_path,
                                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(2)}
    procs["shore"] = subprocess.Popen(mission_argv(fleet, "--shore", "--out", tmp_path / "shore"), env=env,
                                      cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    procs["rogue"] = subprocess.Popen([sys.executable, "-c", ROGUE, "150"], cwd=tmp_path, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, env={
                                          **env, "ASV_FLEET_DOMAIN_ID": str(ros_domain_id), "ASV_FLEET_NODE": "rogue",
                                          "ASV_FLEET_STATIC_PEERS": "127.0.0.1"})
    ctx = Context()
    rclpy.init(context=ctx, domain_id=local["shore"])
    try:
        from rclpy.executors import SingleThreadedExecutor

        node = rclpy.create_node("pause_probe", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        end = time.monotonic() + 150
        while len(journal_samples(tmp_path / "boat1", "boat1")) < 5:  # boat1 under way
            assert time.monotonic() < end and procs["boat1"].poll() is None, "boat1 never got under way"
            time.sleep(0.2)
        for what in ("pause", "resume"):
            client = node.create_client(Trigger, f"/boat1/{what}")
            assert client.wait_for_service(timeout_sec=30.0), f"/boat1/{what} not offered by the shore"
            fut = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(fut, timeout_sec=30.0)
            assert fut.result() is not None and fut.result().success, f"/boat1/{what}"
            if what == "pause":
                while not any(json.loads(ln)["status"]["state"] == "paused" and json.loads(ln)["status"]["samples"]
                              for ln in (tmp_path / "boat1" / "status.jsonl").read_text().splitlines()):
                    assert time.monotonic() < end, "boat1 never held"
                    time.sleep(0.1)
        outs = {k: p.communicate(timeout=max(1.0, end - time.monotonic()))[0] for k, p in procs.items()}
    finally:
        rclpy.try_shutdown(context=ctx)
        for p in procs.values():
            stop_process(p, timeout=10.0)
    assert all(p.returncode == 0 for p in procs.values()), outs
    core = simulated(fleet)
    for i in range(2):
        folder = tmp_path / f"boat{i}"
        report = json.loads((folder / "report_boat.json").read_text())
        assert report["complete"] and report["visited"] == core.paths[i].tolist(), f"boat{i} left the simulator"
        samples = journal_samples(folder, f"boat{i}")
        assert [list(s.cell) for s in samples] == report["visited"]
        assert all(s.wall is not None for s in samples) and samples[0].mission_time == 0.0
        assert (folder / "bag" / "0" / "metadata.yaml").exists() and (folder / "params" / "fleet_radio.xml").exists()
        assert report["radio"]["passed"] > 0 and report["radio"]["acks"], report["radio"]
        radio = report["radio"]  # the rogue's messages were refused by reason, and the paths above are unchanged
        assert radio["auth_bad_tag"] >= 1 and radio["auth_malformed"] >= 1 and radio["auth_bytes"] > 0, radio
        assert json.loads((folder / "visits_auth.json").read_text())  # the receiver's counters, for a reboot
    replayed = int(re.search(r"as boat(\d)", outs["rogue"]).group(1))  # its teammate refused the replay (it had the newer one)
    assert json.loads((tmp_path / f"boat{1 - replayed}" / "report_boat.json").read_text())["radio"]["auth_replay"] >= 1
    header = json.loads((tmp_path / "boat1" / "journal" / "boat1.journal").read_text().splitlines()[0])
    assert header["fleet_id"] == load_fleet(fleet).fleet_id and header["time_scale"] == 10.0
    starts = [json.loads((tmp_path / f"boat{i}" / "report_boat.json").read_text())["start_wall"] for i in range(2)]
    assert abs(starts[1] - starts[0]) >= 1.0  # boat1's clock runs 2 s ahead: it started on its own clock
    shore = json.loads((tmp_path / "shore" / "shore_report.json").read_text())
    assert shore["finished"] and shore["unacknowledged"] == {}
    heard = read_bag(tmp_path / "shore" / "bag" / "0")
    assert "/fleet/status" in heard and "/fleet/command" in heard

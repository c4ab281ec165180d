"""A fleet deployed over a faulty radio on this one machine: each boat a network namespace, the kernel makes the faults.

Each boat is brought up as on its own computer (``fleet_mission --boat N`` in namespace ``b<N>``), the shore station
in ``shore`` (test/netns.py: a bridge, nft loss, tbf rate, link-down partitions, multicast dropped; Fast DDS on
UDPv4 only; each computer's local nodes on a domain of their own, since the namespaces share /dev/shm). Two runs:

- **lossy** (3 boats + shore, 20 % loss each way and 20 kbit/s on every boat's link, clock offsets of +-3 s, the
  shore's signed start for a time 30 s ahead, the shore killed mid-mission): every boat completes; the coordinated
  boats follow their team models, which messages only confirm, so the paths are ``simulate_team``'s exactly unless
  a boat declared a teammate down or corrected one (then the team reward must lie within -16 % .. +3 % of the
  simulator's: ``simulate_team`` itself at this loss, 36 % per delivery, against no loss, seed by seed over 40
  seeds: -15.8 % .. +0.0 %, mean -0.9 %; the +3 % is for the radio's timing, which a step-synchronous simulator
  does not have); the boats' own journals hold the whole mission without the shore. boat2 flies a MAVLink autopilot
  (``mavlink-sim``: the project's boat simulator over MAVLink on its computer's loopback, the bridge in front).
- **disruptions** (3 boats, no shore: they start at ``start_at``): boat1 partitioned for 30 s continues alone and
  its samples of the cut reach a teammate after it; boat0's processes killed (SIGKILL, all of its namespace) and
  restarted with the same folder resume its journal; boat2 started 20 s late joins. No sample is lost or
  journaled twice; the first-visit credit counts each cell once.

The figures (completion, reward vs the simulator, messages sent / heard, bytes/s on each boat's link) are printed
(``pytest -s``). Every wait is on an event (a journal's samples, a process's exit) and bounded; the fixed waits are
the scenario's own (the 30 s partition, the 20 s late start). Needs root, ``ip``, ``tc``, ``nft``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")

import netns  # noqa: E402
from test_fleet_bringup import deploy_fleet, domains_beside, journal_samples, mission_argv, simulated  # noqa: E402

from asv_sampling.core.journal import read_journal  # noqa: E402
from asv_sampling.core.metrics import evaluate_paths  # noqa: E402
from asv_sampling.core.scoremaps import load_scoremap  # noqa: E402

HOSTS = ("b0", "b1", "b2", "shore")
BOATS = ("boat0", "boat1", "boat2")
TIME_SCALE = 4.0  # mission seconds per wall second on every boat's own clock
LOSS = 1 - 0.8**2  # 20 % on each boat's interface: a frame between two boats crosses two of them


testbed, bed = netns.module_fixtures(HOSTS)


class Deployment:
    """The fleet file, the computers' processes in their namespaces and their folders, for one run."""

    def __init__(self, bed: netns.Testbed, folder: Path, ros_env: dict, fleet_domain: int, **fleet) -> None:
        self.bed, self.folder = bed, folder
        local = dict(zip((*BOATS, "shore"), domains_beside(fleet_domain, 4), strict=True))
        hosts = {name: bed.host(h).address for name, h in zip((*BOATS, "shore"), HOSTS, strict=True)}
        self.fleet = deploy_fleet(folder, 3, fleet_domain, local, hosts, sim={"time_scale": TIME_SCALE}, **fleet)
        shutil.rmtree(folder / "fleet.keys")  # the keys as a user makes them: the fleet_keys CLI
        made = subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_keys", "init", str(self.fleet)],
                              capture_output=True, text=True, timeout=60, env=ros_env)
        assert made.returncode == 0 and (folder / "fleet.keys" / "fleet" / "0.key").exists(), made.stderr
        self.env = {**ros_env, "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, *args: object) -> subprocess.Popen:
        host = "shore" if name == "shore" else f"b{name[-1]}"
        role = ("--shore",) if name == "shore" else ("--boat", name)
        with open(self.folder / f"{name}.out", "a") as log:
            p = self.bed.popen(host, mission_argv(self.fleet, *role, "--out", self.folder / name, *args), self.env,
                               stdout=log, stderr=subprocess.STDOUT, cwd=self.folder)
        self.procs[name] = p
        return p

    def kill(self, host: str) -> None:
        """Everything of that computer dies at once (SIGKILL to every process of its namespace): a power cut."""
        netns._kill_ns_processes(self.bed.host(host).ns)

    def samples(self, boat: str) -> list:
        return journal_samples(self.folder / boat, boat)

    def wait(self, what: str, cond, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}; " + self.tails())
            time.sleep(0.2)

    def finish(self, names, timeout: float) -> dict[str, int]:
        self.wait(f"{', '.join(names)} to finish", lambda: all(self.procs[n].poll() is not None for n in names),
                  timeout)
        return {n: self.procs[n].returncode for n in names}

    def tails(self) -> str:
        out = []
        for f in sorted(self.folder.glob("*.out")):
            lines = f.read_text(errors="replace").splitlines()[-3:]
            out.append(f"{f.stem}: " + " | ".join(lines))
        return " || ".join(out)

    def report(self, boat: str) -> dict:
        return json.loads((self.folder / boat / "report_boat.json").read_text())


TRIGGER = textwrap.dedent("""
    import sys, rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger
    rclpy.init()
    node = rclpy.create_node("operator")
    client = node.create_client(Trigger, sys.argv[1])
    if not client.wait_for_service(timeout_sec=60.0):
        sys.exit(f"{sys.argv[1]} not offered")
    future = client.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, future, timeout_sec=60.0)
    print(future.result().message if future.result() is not None else "no answer", flush=True)
    sys.exit(0 if future.result() is not None and future.result().success else 1)
""")


def _radio(dep: Deployment, boat: str) -> dict:
    try:
        return json.loads((dep.folder / boat / "radio.json").read_text())
    except (OSError, ValueError):
        return {}


def _link_bytes(bed: netns.Testbed) -> dict[str, int]:
    return {h: bed.counters(h)["tx_bytes"] for h in HOSTS}


def _figures(dep: Deployment, sent_before: dict[str, int], bed: netns.Testbed, span: float) -> list[str]:
    """One line per boat: how it ended, its radio's counters (messages, payload and envelope bytes, refusals) and
    the bytes per second its interface really sent (every DDS packet: discovery, heartbeats, status, visits)."""
    after = _link_bytes(bed)
    lines = []
    for i, b in enumerate(BOATS):
        r = dep.report(b)
        radio = r["radio"]
        wall = (r["end_wall"] or 0) - (r["start_wall"] or 0)
        refused = sum(v for k, v in radio.items() if k.startswith("auth_") and k != "auth_bytes")
        lines.append(f"{b}: {r['end_reason']}, {r['samples']} samples in {wall:.1f} s wall, sent "
                     f"{radio['sent_messages']} visits messages ({radio['repeats']} repeats, {radio['sent_bytes']} B of "
                     f"which {radio['auth_bytes']} B envelopes), heard {radio['heard_messages']}, passed "
                     f"{radio['passed']} to the planner, refused {refused}; link tx "
                     f"{(after[HOSTS[i]] - sent_before[HOSTS[i]]) / span:.0f} B/s over {span:.0f} s; corrections "
                     f"{r['corrections']}, declared down {r['declared_down']}")
    return lines


@pytest.mark.timeout(300)
def test_three_boats_on_a_lossy_slow_radio_complete_as_simulated_and_the_shore_may_die(bed, ros_env, ros_domain_id,
                                                                                         tmp_path):
    dep = Deployment(bed, tmp_path, ros_env, ros_domain_id, horizon=40,  # boat2 flies a MAVLink autopilot (simulated)
                     boats=[{"name": "boat0"}, {"name": "boat1"}, {"name": "boat2", "autopilot": "mavlink-sim"}])
    for h in HOSTS[:3]:
        bed.set_loss(h, 20, "both")  # each boat's interface: 36 % of the frames between two boats are lost
        bed.set_rate(h, 20)  # kbit/s each way
    before, t0 = _link_bytes(bed), time.monotonic()
    for i, offset in enumerate((0.0, 3.0, -3.0)):  # boat1's clock 3 s ahead, boat2's 3 s behind
        dep.start(BOATS[i], "--clock-offset", offset)
    dep.start("shore", "--no-start", "--start-in", 8)  # a start it sends says: 8 s from now, each boat by its clock
    # Own reader + 2 teammates (+ the shore's, which the mission does not need). Seen twice in a row on a quiet
    # machine (Dec 21): every boat stuck at 3 readers for 200 s, one reader (by the symmetry, the shore's visits
    # reader) never matched while the shore heard every boat's status: an open discovery bug under 20 % loss with
    # static peers (docs/DEPLOY.md); the mission itself needs only the teammates.
    dep.wait("every boat's radio matched with its teammates",
             lambda: all(_radio(dep, b).get("readers", 0) >= 3 for b in BOATS), 200)
    matched, at_match = time.monotonic() - t0, _link_bytes(bed)
    local = yaml.safe_load(dep.fleet.read_text())["network"]["local_domain_id"]["shore"]
    operator = dep.bed.popen("shore", [sys.executable, "-c", TRIGGER, "/fleet/start"],
                             {**dep.env, "ROS_DOMAIN_ID": str(local)}, stdout=subprocess.PIPE, text=True)
    assert operator.wait(90) == 0, operator.stdout.read()  # the operator on the shore laptop: start the fleet
    dep.wait("every boat under way", lambda: all(len(dep.samples(b)) >= 10 for b in BOATS), 150)
    dep.kill("shore")  # the shore laptop dies mid-mission
    killed_at = {b: len(dep.samples(b)) for b in BOATS}
    codes = dep.finish(BOATS, 150)
    span = time.monotonic() - t0
    assert codes == dict.fromkeys(BOATS, 0), dep.tails()
    core = simulated(dep.fleet)
    reports = [dep.report(b) for b in BOATS]
    for b, r in zip(BOATS, reports, strict=True):
        assert r["complete"] and r["samples"] == 41 and r["radio"]["acks"], (b, r["end_reason"], r["radio"])
        assert [list(s.cell) for s in dep.samples(b)] == r["visited"]  # the journal holds the whole mission
    grid = load_scoremap(yaml.safe_load(dep.fleet.read_text())["field"])
    merged = evaluate_paths(grid, [np.array(r["visited"]) for r in reports])  # from the boats' records alone
    ros, sim = merged["discounted_reward"], core.metrics["discounted_reward"]
    at_loss = simulated(dep.fleet, loss=LOSS).metrics
    disturbed = sum(r["corrections"] + r["declared_down"] for r in reports)
    exact = all(r["visited"] == p.tolist() for r, p in zip(reports, core.paths, strict=True))
    starts = [r["start_wall"] for r in reports]
    print(f"\nlossy run: matched {matched:.0f} s after the bring-up began; shore killed at samples {killed_at}; team "
          f"discounted reward {ros:.3f} vs simulate_team "
          f"{sim:.3f} ({100 * (ros / sim - 1):+.2f} %; at {LOSS:.0%} loss {at_loss['discounted_reward']:.3f}: "
          f"{100 * (ros / at_loss['discounted_reward'] - 1):+.2f} %), paths exact: {exact}, corrections + downs {disturbed}; "
          f"starts on the boats' clocks {[f'{s - starts[0]:+.2f}' for s in starts]} s")
    print("\n".join(_figures(dep, before, bed, span)))
    end = _link_bytes(bed)
    print("link tx after every radio matched (the mission; the shore gone midway): " + ", ".join(
        f"{b} {(end[h] - at_match[h]) / (span - matched):.0f} B/s" for b, h in zip(BOATS, HOSTS, strict=False))
        + f"; before (discovery, {matched:.0f} s): " + ", ".join(
        f"{b} {(at_match[h] - before[h]) / matched:.0f} B/s" for b, h in zip(BOATS, HOSTS, strict=False)))
    if disturbed == 0:
        assert exact and ros == pytest.approx(sim, rel=1e-12)
    else:
        assert 0.84 * sim <= ros <= 1.03 * sim
    assert (tmp_path / "shore" / "bag" / "0").is_dir()  # what reached the shore before it died


@pytest.mark.timeout(360)
def test_a_partition_a_reboot_and_a_late_boat_lose_nothing(bed, ros_env, ros_domain_id, tmp_path):
    start_at = time.time() + 30.0
    dep = Deployment(bed, tmp_path, ros_env, ros_domain_id, horizon=60, start_at=start_at,
                     network={"linger": 20.0})
    before, t0 = _link_bytes(bed), time.monotonic()
    dep.start("boat0")
    dep.start("boat1")
    dep.wait("boat1 under way", lambda: len(dep.samples("boat1")) >= 3, 120)
    bed.partition("b1")  # boat1 out of range of everybody for 30 s
    cut = (time.time(), time.time() + 30.0)
    time.sleep(max(0.0, start_at + 20.0 - time.time()))
    late = time.time() - start_at
    dep.start("boat2")  # boots 20 s after the start time
    time.sleep(max(0.0, cut[1] - time.time()))
    bed.heal("b1")
    journal0 = tmp_path / "boat0" / "journal" / "boat0.journal"

    def from_boat1() -> set:
        state = read_journal(journal0)[0]
        return {m for m in state.heard_msgs if m[0] == 1} if state is not None else set()

    before_heal = from_boat1()

    def cut_heard_by_boat0() -> bool:  # a boat1 message heard after the heal, and boat0 knows every cell of the cut
        alone = {c.cell for c in dep.samples("boat1") if cut[0] <= c.wall <= cut[1]}
        state = read_journal(journal0)[0]  # (the journal's heard cells: only those new to boat0)
        known = set(state.heard) | {c.cell for c in state.samples} if state is not None else set()
        return bool(alone) and from_boat1() > before_heal and alone <= known

    dep.wait("boat1's cells of the cut to reach boat0 after the heal", cut_heard_by_boat0, 90)
    dep.kill("b0")  # boat0's computer loses power ...
    at_kill = len(dep.samples("boat0"))
    time.sleep(2.0)
    dep.start("boat0")  # ... and comes back: the same command, the same folder
    codes = dep.finish(BOATS, 200)
    span = time.monotonic() - t0
    assert codes == dict.fromkeys(BOATS, 0), dep.tails()
    samples = {b: dep.samples(b) for b in BOATS}
    reports = {b: dep.report(b) for b in BOATS}
    heard = {b: set(read_journal(tmp_path / b / "journal" / f"{b}.journal")[0].heard) for b in BOATS}
    for b in BOATS:
        cells = [s.cell for s in samples[b]]
        assert len(cells) == 61 and [list(c) for c in cells] == reports[b]["visited"], b  # none lost, none twice
        assert all(abs(a[0] - c[0]) + abs(a[1] - c[1]) <= 1 for a, c in zip(cells, cells[1:], strict=False)), b  # one path
        assert all(s1.wall >= s0.wall for s0, s1 in zip(samples[b], samples[b][1:], strict=False)), b
    # the reboot: boat0 resumed its own journal (one header, the samples before the kill kept), a second bag
    lines = (tmp_path / "boat0" / "journal" / "boat0.journal").read_text().splitlines()
    assert sum('"kind":"header"' in ln for ln in lines) == 1 and reports["boat0"]["resumed"]
    assert (tmp_path / "boat0" / "bag" / "1").is_dir() and at_kill < 61
    # the partition: boat1 went on alone, and what it sampled during the cut reached boat0 after the heal (in its
    # first message heard then: nothing sent during the cut was needed)
    alone = [s.cell for s in samples["boat1"] if cut[0] <= s.wall <= cut[1]]
    assert len(alone) >= 5, alone
    broadcast = {s.cell for s in samples["boat1"][: 5 * (len(samples["boat1"]) // 5)]}
    assert set(alone) & broadcast <= heard["boat0"] | {s.cell for s in samples["boat0"]}, \
        "boat1's cells of the cut never reached boat0"
    # the late boat: started 20 s after start_at on its clock, heard its teammates and was heard
    assert reports["boat2"]["start_wall"] >= start_at + 20.0 and heard["boat2"]
    assert heard["boat2"] & {s.cell for s in samples["boat0"]} and (heard["boat0"] | heard["boat1"]) & {
        s.cell for s in samples["boat2"]}
    # every distinct cell credited once, to its first sampler
    grid = load_scoremap(yaml.safe_load(dep.fleet.read_text())["field"])
    merged = evaluate_paths(grid, [np.array(reports[b]["visited"]) for b in BOATS])
    credited = sum(int(np.count_nonzero(np.asarray(x) > 0)) for x in merged["per_sample_discounted"])
    assert credited == len({tuple(c) for b in BOATS for c in reports[b]["visited"] if grid.scores[tuple(c)] > 0})
    print(f"\ndisruptions run: boat0 killed at {at_kill} samples and resumed; boat1 sampled {len(alone)} cells alone "
          f"in the 30 s cut; boat2 booted {late:.1f} s after start_at, its first sample "
          f"{reports['boat2']['start_wall'] - start_at:.1f} s after it; team "
          f"discounted reward {merged['discounted_reward']:.3f} (simulate_team without disruptions "
          f"{simulated(dep.fleet).metrics['discounted_reward']:.3f})")
    print("\n".join(_figures(dep, before, bed, span)))

"""fleet_report: the boats' own records merged into one report, by the same builder as fleet_mission's.

- one real fleet_mission over DDS (3 kinematic boats, one dock, radios on): merging its journals gives the report
  fleet_mission wrote (same paths, times, values, index-rule and truth rewards, messages, byte-identical GIS
  exports), from the whole folder or from one folder per boat; a subset reports the absent boat as missing;
- a planner killed mid-write and resumed from its journal merges to one continuous path, no sample lost or twice;
- the mission-time credit on hand-built journals (wall clocks, a late boat), where it and the index rule differ;
- mixed fleets, a boat twice, missing and corrupt journals: clear errors naming file, field and value.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from asv_sampling.cli.fleet_report import main as fleet_report
from asv_sampling.core.journal import Journal, read_journal
from asv_sampling.core.metrics import evaluate_paths, evaluate_paths_by_time
from asv_sampling.core.scoremaps import load_scoremap
from asv_sampling.fleet.merge import fleet_id_of
from asv_sampling.paths import share_path

FIELD = share_path("config", "fields", "demo_bay.npz")
EXPORTS = ("samples.csv", "samples.geojson", "paths.geojson", "paths.kml")


@pytest.fixture(scope="module")
def grid():
    return load_scoremap(FIELD)


def _run_report(*args: str | Path) -> tuple[int, dict]:
    """fleet_report in this process (its main is the console script's); the report it wrote, if any."""
    argv = [str(a) for a in args]
    code = fleet_report(argv)
    out = Path(argv[argv.index("--out") + 1])
    return code, json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else {}


def _merge(*dirs: Path, config: Path, tolerance: float = 3.0) -> dict:
    """fleet_report's steps without the files (plots cost seconds): the report dict."""
    from asv_sampling.fleet.merge import check_one_fleet, fleet_description, merge_report, read_records
    from asv_sampling.fleet.placement import load_field

    records = read_records(dirs)
    fleet, fleet_id = fleet_description(dirs, config)
    grid = load_field(fleet)
    check_one_fleet(records, fleet, grid, fleet_id)
    return merge_report(fleet, grid, records, clock_tolerance=tolerance)


# --- against a real fleet_mission -------------------------------------------------------------------------------
@pytest.mark.timeout(240)
def test_merging_a_fleet_missions_journals_gives_its_report(ros_env, tmp_path, grid, capsys):
    cfg = tmp_path / "fleet.yaml"
    cfg.write_text(yaml.safe_dump({"field": str(FIELD), "time_limit": 150, "sim": {"time_scale": 20.0},
                                   "planner": {"method": "policy"}, "truth": {"field": "shifted:3,0"}}))
    mission = tmp_path / "mission"
    r = subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_mission", "--config", str(cfg), "--boats", "3",
                        "--horizon", "10", "--seed", "4", "--start", "same", "--comm-range", "0.3",
                        "--comm-period", "4", "--out", str(mission)],
                       env=ros_env, cwd=tmp_path, capture_output=True, text=True, timeout=200)
    assert r.returncode == 0, r.stdout + r.stderr
    want = json.loads((mission / "report.json").read_text())

    code, got = _run_report(mission, "--out", tmp_path / "merged")
    assert code == 0 and got["complete"] and got["end_reason"] == "all boats finished"
    assert f"fleet_report complete: 3 boats, steps [10, 10, 10], prior-score reward {got['team']['discounted_reward']:.3f}" \
        in capsys.readouterr().out
    for a, b in zip(want["boats"], got["boats"], strict=True):
        for key in ("name", "state", "visited", "sampled_at", "values", "discounted_reward_index_rule",
                    "truth_discounted_reward_index_rule", "messages", "decisions"):
            assert b[key] == a[key], (a["name"], key)
    for key in ("discounted_reward_index_rule", "reward_curve_index_rule", "total_reward", "overlap",
                "repeat_visits", "messages"):
        assert got["team"][key] == want["team"][key], key
    for key in ("discounted_reward_index_rule", "total_reward", "per_boat_discounted_index_rule", "field", "seed"):
        assert got["truth"][key] == want["truth"][key], key
    for key in ("starts", "seed", "horizon", "method", "gamma", "grid_shape", "bag_messages"):
        assert got[key] == want[key], key  # bag_messages: the mission's one bag, referenced once for its 3 boats
    assert got["records"]["boat2"]["bags"] == [{"path": str(mission / "bag"), "messages": want["bag_messages"]}]
    for f in EXPORTS:  # the GIS files are byte for byte fleet_mission's
        assert (tmp_path / "merged" / f).read_bytes() == (mission / f).read_bytes(), f
    assert (tmp_path / "merged" / "paths.png").stat().st_size > 1000
    # the fleet's posterior map of the measured values: the one fleet_mission wrote, GeoTIFFs byte for byte
    assert want["posterior"]["measurements"] == sum(len(b["values"]) for b in want["boats"]) == 33
    assert want["posterior"]["files"]
    assert {**got["posterior"], "boats": None} == {**want["posterior"], "boats": None}
    for f in ("posterior_mean.tif", "posterior_std.tif"):
        assert (tmp_path / "merged" / f).read_bytes() == (mission / f).read_bytes(), f
    assert (tmp_path / "merged" / "posterior_mean.png").stat().st_size > 1000
    for key in ("map_rmse", "posterior_rmse", "prior_rmse"):
        assert got["truth"][key] == want["truth"][key], key
    assert (tmp_path / "merged" / "rewards.png").stat().st_size > 1000
    # the headline: credit by the journals' clock, checked against the core
    states = [read_journal(mission / "journal" / f"boat{i}.journal")[0] for i in range(3)]
    paths = [np.array([x.cell for x in s.samples]) for s in states]
    if got["credit"]["clock"] == "wall":  # journals with wall times: the boats' UTC clocks, scaled
        start = min(s.header.get("start_wall", s.samples[0].wall) for s in states)
        times = [[(x.wall - start) * s.header.get("time_scale", 1.0) for x in s.samples] for s in states]
    else:  # journals without: the samples' ROS time, one /clock here
        assert got["credit"]["clock"] == "ros_time"
        t0 = min(s.samples[0].t for s in states)
        times = [[x.t - t0 for x in s.samples] for s in states]
    for b, ts in zip(got["boats"], times, strict=True):
        assert b["fleet_time"] == pytest.approx(ts, abs=1e-9), b["name"]
    by_time = evaluate_paths_by_time(grid, paths, times, 0.99, tolerance=got["credit"]["clock_tolerance_s"])
    assert got["team"]["discounted_reward"] == pytest.approx(by_time["discounted_reward"], rel=1e-12)
    assert got["team"]["discounted_reward_index_rule"] == evaluate_paths(grid, paths, 0.99)["discounted_reward"]
    for rep in (got, want):  # never above the index rule; fleet_mission's clock is each boat's sampled_at
        assert rep["team"]["discounted_reward"] <= rep["team"]["discounted_reward_index_rule"] + 1e-12
    assert want["credit"]["clock"] == "sampled_at"

    # one folder per boat, as each boat's own computer writes it: the same report
    for i in range(3):
        (tmp_path / f"boat{i}" / "journal").mkdir(parents=True)
        shutil.copy(mission / "journal" / f"boat{i}.journal", tmp_path / f"boat{i}" / "journal")
        shutil.copy(mission / "fleet.json", tmp_path / f"boat{i}")
    code, per_boat = _run_report(*(tmp_path / f"boat{i}" for i in range(3)), "--out", tmp_path / "per_boat")
    assert code == 0
    assert {**per_boat, "records": None, "bag_messages": None} == {**got, "records": None, "bag_messages": None}
    assert per_boat["records"]["boat1"]["journal"] == str(tmp_path / "boat1" / "journal" / "boat1.journal")

    # a subset: boat1's records never came back; it is reported missing, the others are scored as they are
    code, part = _run_report(tmp_path / "boat0", tmp_path / "boat2", "--out", tmp_path / "subset")
    assert code == 1 and not part["complete"] and part["missing"] == ["boat1"]
    assert part["end_reason"] == "missing: boat1" and part["boats"][1]["missing"] is True
    assert part["boats"][1]["visited"] == [] and part["boats"][1]["state"] == "missing"
    assert part["team"]["discounted_reward_index_rule"] == evaluate_paths(grid, [paths[0], paths[2]], 0.99)[
        "discounted_reward"]
    assert "boat1: missing: no records of this boat were given" in capsys.readouterr().err

    # boat1 twice: its own folder and the whole mission's
    code, _ = _run_report(mission, tmp_path / "boat1", "--out", tmp_path / "twice")
    err = capsys.readouterr().err
    assert code == 2 and "field 'boat': boat index 1 (boat1) already comes from" in err
    assert str(mission / "journal" / "boat1.journal") in err and not (tmp_path / "twice").exists()


# --- hand-built records --------------------------------------------------------------------------------------------
def _fleet_file(tmp_path: Path, n_boats: int = 2, horizon: int = 4, seed: int = 3) -> Path:
    p = tmp_path / "fleet.yaml"
    p.write_text(yaml.safe_dump({"field": str(FIELD), "n_boats": n_boats, "horizon": horizon, "seed": seed}))
    return p


def _journal(folder: Path, boat: int, cells: list[tuple[int, int]], walls: list[float] | None = None, *,
             seed: int = 3, fleet_id: str = "", name: str | None = None, time_scale: float = 1.0,
             times: list[float] | None = None) -> Path:
    """A boat's journal as its planner writes one (core/journal.py), in ``folder``/journal/."""
    name = name or f"boat{boat}"
    path = folder / "journal" / f"{name}.journal"
    header = {"boat": boat, "seed": seed, "grid_shape": [40, 40], "theta_hash": "x", "name": name,
              "fleet_id": fleet_id, "time_scale": time_scale}
    if walls is not None:
        header["start_wall"] = walls[0]
    j, _ = Journal.open(path, header)
    stamps = times if times is not None else [float(k) for k in range(len(cells))]
    for k, cell in enumerate(cells):
        j.record_sample(cell, stamps[k], stamps[k] - stamps[0], k, 0, None, 1.0, None,
                        wall=None if walls is None else walls[k])
    j.close()
    return path


T0 = 1_790_000_000.0  # an epoch second (UTC), the boats' clocks


def test_mission_time_credit_differs_from_the_index_rule_when_a_boat_started_late(tmp_path, grid, capsys):
    """boat1 was delayed at the dock: it reaches (5, 3) at its index 2 a minute after boat0 sampled it at index 3.
    The index rule pays boat1 (index 2 < 3); the mission-time rule pays boat0, who was really there first."""
    cfg = _fleet_file(tmp_path)
    fid = fleet_id_of(cfg)
    a = [(5, 0), (5, 1), (5, 2), (5, 3), (5, 4)]
    b = [(7, 3), (6, 3), (5, 3), (4, 3), (3, 3)]
    wa = [T0 + 2.5 * k for k in range(5)]
    wb = [T0 + 60.0 + 2.5 * k for k in range(5)]
    _journal(tmp_path / "b0", 0, a, wa, fleet_id=fid)
    _journal(tmp_path / "b1", 1, b, wb, fleet_id=fid)
    code, rep = _run_report(tmp_path / "b0", tmp_path / "b1", "--out", tmp_path / "out", "--config", cfg)
    assert code == 0, capsys.readouterr().err
    paths = [np.array(a), np.array(b)]
    by_index = evaluate_paths(grid, paths, 0.99)
    by_time = evaluate_paths_by_time(grid, paths, [[w - T0 for w in wa], [w - T0 for w in wb]], 0.99, tolerance=3.0)
    assert by_time["discounted_reward"] < by_index["discounted_reward"]  # the rules differ here
    assert rep["team"]["discounted_reward"] == by_time["discounted_reward"]
    assert rep["team"]["discounted_reward_index_rule"] == by_index["discounted_reward"]
    assert rep["team"]["total_reward"] == pytest.approx(by_index["total_reward"])
    assert [b["discounted_reward"] for b in rep["boats"]] == by_time["per_boat_discounted"]
    assert [b["discounted_reward_index_rule"] for b in rep["boats"]] == by_index["per_boat_discounted"]
    assert rep["credit"] == {"headline": "mission_time", "clock": "wall", "clock_tolerance_s": 3.0,
                             "index_rule": "discounted_reward_index_rule", "clock_tolerance_clock_s": 3.0,
                             "time_scale": 1.0}
    assert rep["boats"][1]["fleet_time"] == [60.0 + 2.5 * k for k in range(5)]
    assert rep["boats"][1]["sampled_at"] == [float(k) for k in range(5)]  # its own mission time, as fleet_mission
    assert rep["fleet_id"] == fid and rep["fleet_start_utc"] == "2026-09-21T14:13:20.000Z"
    assert "index rule" in capsys.readouterr().out  # the terminal line shows both when they differ
    # a clock tolerance wider than the delay: a near-tie, so the index rule decides
    wide = _merge(tmp_path / "b0", tmp_path / "b1", config=cfg, tolerance=90.0)
    assert wide["team"]["discounted_reward"] == by_index["discounted_reward"]
    assert wide["team"]["near_ties"] >= 1


def test_a_rehearsals_wall_clock_is_scaled_to_mission_seconds(tmp_path, grid):
    """x20: boat1's clock 3 s later is 60 mission seconds later; the clock tolerance (seconds of the boats'
    clocks, their offsets) is scaled alike, so those 3 s cannot decide who was first at (5, 3): the index rule."""
    cfg = _fleet_file(tmp_path)
    a = [(5, 0), (5, 1), (5, 2), (5, 3), (5, 4)]
    b = [(7, 3), (6, 3), (5, 3), (4, 3), (3, 3)]
    _journal(tmp_path / "b0", 0, a, [T0 + 0.125 * k for k in range(5)], time_scale=20.0)
    _journal(tmp_path / "b1", 1, b, [T0 + 3.0 + 0.125 * k for k in range(5)], time_scale=20.0)
    rep = _merge(tmp_path / "b0", tmp_path / "b1", config=cfg, tolerance=3.5)
    assert rep["boats"][1]["fleet_time"] == pytest.approx([60.0 + 2.5 * k for k in range(5)])
    assert rep["boats"][1]["sampled_at"] == [float(k) for k in range(5)] and rep["credit"]["clock"] == "wall"
    assert (rep["credit"]["clock_tolerance_s"], rep["credit"]["time_scale"]) == (70.0, 20.0)
    assert rep["team"]["near_ties"] == 1
    assert rep["team"]["discounted_reward"] == evaluate_paths(grid, [np.array(a), np.array(b)], 0.99)[
        "discounted_reward"]
    tight = _merge(tmp_path / "b0", tmp_path / "b1", config=cfg, tolerance=0.5)  # 10 mission s: boat0 first
    assert tight["team"]["near_ties"] == 0
    assert tight["team"]["discounted_reward"] < rep["team"]["discounted_reward"]


def test_a_crash_resumed_journal_merges_to_one_continuous_path(tmp_path, grid):
    """The planner is killed while writing sample 6 (a torn last line) and resumed from its journal: the merge
    holds every sample once, in order, as one path; the torn record is not a sample."""
    from asv_sampling.core.mission import BoatMission
    from asv_sampling.core.policy import load_theta

    policy = load_theta(None)
    cfg = _fleet_file(tmp_path, n_boats=1, horizon=12, seed=7)
    path = tmp_path / "b0" / "journal" / "boat0.journal"
    whole = BoatMission.with_policy(grid, 0, policy, 7, comm_period=4)
    whole.start((10, 10), 0.0)
    for t in range(1, 13):
        whole.decide()
        whole.sample(None, float(t))

    first = BoatMission.with_policy(grid, 0, policy, 7, comm_period=4)
    header = first.journal_header(7, policy, False, "boat0")
    first.open_journal(str(path), header)
    first.start((10, 10), 0.0)
    for t in range(1, 6):
        first.decide()
        first.sample(None, float(t))
    first.decide()
    first.journal.close()
    with open(path, "ab") as fh:  # killed mid-write: half of sample 6's record reached the disk
        fh.write(b'{"kind":"sample","cell":[1')
    again = BoatMission.with_policy(grid, 0, policy, 7, comm_period=4)
    assert again.resume_journal(str(path), header)
    again.decide()
    for t in range(6, 13):
        again.sample(None, float(t))
        if t < 12:
            again.decide()
    again.journal.close()

    code, rep = _run_report(tmp_path / "b0", "--out", tmp_path / "out", "--config", cfg)
    assert code == 0 and rep["complete"]
    boat = rep["boats"][0]
    assert boat["visited"] == [list(c) for c in whole.visited]  # one path, the uninterrupted mission's
    assert len(boat["visited"]) == 13 and boat["sampled_at"] == [float(t) for t in range(13)]
    assert rep["team"]["discounted_reward_index_rule"] == evaluate_paths(grid, [np.array(whole.visited)], 0.99)[
        "discounted_reward"]
    kinds = [json.loads(line)["kind"] for line in path.read_text().splitlines()]  # the resume cut the torn line
    assert kinds.count("sample") == 13 and kinds.count("broadcast") == 0


def test_mixed_fleets_and_bad_records_are_refused_naming_file_field_value(tmp_path, capsys):
    cfg = _fleet_file(tmp_path)
    a, b = [(5, 0), (5, 1)], [(7, 3), (6, 3)]
    _journal(tmp_path / "b0", 0, a, fleet_id="aaaa")
    _journal(tmp_path / "b1", 1, b, fleet_id="bbbb")
    _journal(tmp_path / "s1", 1, b, seed=9)
    _journal(tmp_path / "n1", 1, b, name="rover7")
    _journal(tmp_path / "d0", 0, b)
    _journal(tmp_path / "back", 1, b, [T0 + 5, T0 + 4])
    (tmp_path / "empty").mkdir()
    (tmp_path / "unborn" / "journal").mkdir(parents=True)
    (tmp_path / "unborn" / "journal" / "boat1.journal").write_bytes(b'{"kind":"header","for')  # killed creating it
    bad = _journal(tmp_path / "corrupt", 1, b + [(5, 3)])
    lines = bad.read_text().splitlines(keepends=True)
    bad.write_text("".join(lines[:2] + ["{not json\n"] + lines[3:]))
    torn = _journal(tmp_path / "torn", 1, b)
    with open(torn, "ab") as fh:
        fh.write(b'{"kind":"sample","cell":[6,')

    def refused(*dirs: str, config: Path | None = cfg) -> str:
        out = tmp_path / "out"
        args = [*(tmp_path / d for d in dirs), "--out", out] + (["--config", config] if config else [])
        code, rep = _run_report(*args)
        assert code == 2 and not rep
        return capsys.readouterr().err

    j0, j1 = tmp_path / "b0" / "journal" / "boat0.journal", tmp_path / "b1" / "journal" / "boat1.journal"
    assert f"{j1}: header field 'fleet_id' is 'bbbb' but 'aaaa' in {j0}: records of different fleets" \
        in refused("b0", "b1")
    assert f"header field 'fleet_id' is 'aaaa' but the fleet file ({cfg}) is '{fleet_id_of(cfg)}'" \
        in refused("b0")
    _journal(tmp_path / "c0", 0, a)
    assert "s1/journal/boat1.journal: header field 'seed' is 9 but 3 in" in refused("c0", "s1")
    assert "header fields 'boat', 'name' are 1, 'rover7' but the fleet's roster" in refused("c0", "n1")
    assert "field 'boat': boat index 0 (boat0) already comes from" in refused("c0", "d0")
    assert "back/journal/boat1.journal: sample 1 field 'wall' goes back in time" in refused("back")
    assert f"{tmp_path / 'empty'}: no journal: expected" in refused("c0", "empty")
    assert "corrupt/journal/boat1.journal: line 3 is not valid JSON (journal corrupt)" in refused("c0", "corrupt")
    assert "given twice" in refused("c0", "c0")
    assert "unborn/journal/boat1.journal: the journal is empty (its header was never committed" in refused("unborn")
    assert "nowhere: not a folder of boat records" in refused("c0", "nowhere")
    assert "no fleet description: none of the folders holds fleet.json; pass --config" in refused("c0", config=None)
    # a torn last line is what a crash leaves: not an error, the torn record is not a sample
    rep = _merge(tmp_path / "c0", tmp_path / "torn", config=cfg)
    assert rep["boats"][1]["visited"] == [list(c) for c in b] and not rep["complete"]  # horizon 4 not reached
    assert rep["end_reason"] == "not finished: boat0, boat1"
    assert rep["failures"]["boat1"] == "stopped: the journal ends after 1 of 4 steps"


def test_a_boats_status_history_and_summary_give_its_state_and_radio_counters(tmp_path):
    """status.jsonl's last complete line (a torn one after it is skipped) gives state, reason and decisions;
    report_boat.json's radio counters give messages, bytes and deliveries; fleet.json describes the fleet."""
    from asv_sampling.fleet.loading import load_fleet

    fleet = load_fleet(_fleet_file(tmp_path))
    folders = [tmp_path / "b0", tmp_path / "b1"]
    _journal(folders[0], 0, [(5, 0), (5, 1)])
    _journal(folders[1], 1, [(7, 3), (6, 3), (5, 3), (4, 3), (3, 3)])
    for f in folders:  # as a bring-up resolves it, with sections a report does not read (another computer's radio)
        (f / "fleet.json").write_text(json.dumps({**fleet.to_dict(), "network": {"local_domains": {"boat0": 3}}}))
    lines = [{"wall": T0, "status": {"state": "running", "decisions": 0}},
             {"wall": T0 + 9, "status": {"state": "failed", "reason": "autopilot link lost", "decisions": 7,
                                        "decisions_cut": 2, "retargets": 1}}]
    (folders[0] / "status.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines) + '{"wall": 1, "sta')
    (folders[1] / "report_boat.json").write_text(json.dumps({"state": "done", "reason": "horizon reached", "radio": {
        "sent_messages": 5, "sent_bytes": 420, "heard_messages": 9, "heard_bytes": 700}}))
    rep = _merge(*folders, config=None)
    b0, b1 = rep["boats"]
    assert (b0["state"], b0["reason"], b0["failed"], b0["decisions"], b0["decisions_cut"], b0["retargets"]) == (
        "failed", "autopilot link lost", True, 7, 2, 1)
    assert rep["failures"] == {"boat0": "failed: autopilot link lost"} and not rep["complete"]
    assert (b1["state"], b1["messages"], b1["bytes"], b1["received_messages"]) == ("done", 5, 420, 9)
    assert (b0["messages"], b0["bytes"]) == (0, 0)  # no report_boat.json: its journaled broadcasts (none)
    assert (rep["team"]["messages"], rep["team"]["bytes"], rep["team"]["deliveries"]) == (5, 420, 9)
    assert rep["records"]["boat0"]["status"] and rep["records"]["boat1"]["report_boat"]
    # fleet.json files that disagree: records of different fleets
    doc = fleet.to_dict()
    doc["seed"] = 4
    (folders[1] / "fleet.json").write_text(json.dumps(doc))
    from asv_sampling.fleet.merge import MergeError

    with pytest.raises(MergeError, match=r"b1/fleet.json: field 'seed' is 4 but 3 in .*b0/fleet.json"):
        _merge(*folders, config=None)


def _bag(folder: Path, topic: str, n: int, close: bool = True) -> None:
    """A real rosbag2 bag (MCAP) of ``n`` String messages, as the boat recorder writes it; unclosed: killed."""
    from rosbags.typesys import Stores, get_typestore

    from asv_sampling.fleet.bag import BagWriter

    store = get_typestore(Stores.ROS2_JAZZY)
    bag = BagWriter(folder).open()
    bag.add_topic(topic, "std_msgs/msg/String")
    for k in range(n):
        bag.write(topic, k, store.serialize_cdr(store.types["std_msgs/msg/String"](data="{}"), "std_msgs/msg/String"))
    if close:
        bag.close()


def test_the_bring_ups_records_as_it_writes_them(tmp_path, capsys):
    """The layout the per-boat bring-up writes (docs/DEPLOY.md "Boat records"): boat0 aborted by the shore (its
    planner held: 'paused'; report_boat.json's end_reason says why), restarted once (bag/0 closed, bag/1 cut short);
    boat1 killed before its summary (radio.json's counters); the shore's folder is given too and skipped."""
    cfg = _fleet_file(tmp_path)
    fid = fleet_id_of(cfg)
    b0, b1, shore = tmp_path / "boat0", tmp_path / "boat1", tmp_path / "shore"
    _journal(b0, 0, [(5, 0), (5, 1), (5, 2)], [T0, T0 + 2.5, T0 + 5.0], fleet_id=fid)
    _journal(b1, 1, [(7, 3), (6, 3), (5, 3), (4, 3), (3, 3)], [T0 + 1.0 + 2.5 * k for k in range(5)], fleet_id=fid)
    counters = {"sent_messages": 8, "sent_bytes": 340, "repeats": 4, "heard_messages": 15, "heard_bytes": 628,
                "passed": 4, "own": 7, "duplicate": 4, "out_of_range": 0, "unknown_sender": 0, "junk": 0}
    (b0 / "status.jsonl").write_text(json.dumps({"wall": T0 + 6, "status": {"state": "paused", "decisions": 2}}) + "\n")
    (b0 / "report_boat.json").write_text(json.dumps({"state": "paused", "end_reason": "aborted", "radio": counters}))
    (b1 / "radio.json").write_text(json.dumps({**counters, "sent_messages": 3, "passed": 2, "duplicate": 0}))
    _bag(b0 / "bag" / "0", "/boat0/pose", 5)
    _bag(b0 / "bag" / "1", "/boat0/pose", 2, close=False)
    _bag(b1 / "bag" / "0", "/boat1/pose", 7)
    shore.mkdir()
    (shore / "shore_report.json").write_text("{}")

    code, rep = _run_report(b0, b1, shore, "--out", tmp_path / "out", "--config", cfg)
    err = capsys.readouterr().err
    assert code == 1 and f"{shore}: a shore station's records (shore_report.json): not needed" in err
    boat0, boat1 = rep["boats"]
    assert (boat0["state"], boat0["reason"]) == ("aborted", "aborted by the shore after 2 of 4 steps")
    assert rep["failures"]["boat0"] == "aborted: aborted by the shore after 2 of 4 steps"
    assert (boat0["messages"], boat0["bytes"], boat0["received_messages"]) == (8, 340, 8)  # passed + duplicate
    assert (boat1["messages"], boat1["received_messages"]) == (3, 2) and boat1["state"] == "done"
    assert rep["records"]["boat1"]["radio"] and not rep["records"]["boat1"]["report_boat"]
    assert rep["records"]["boat0"]["bags"] == [{"path": str(b0 / "bag" / "0"), "messages": {"/boat0/pose": 5}},
                                               {"path": str(b0 / "bag" / "1"), "messages": None}]
    assert rep["bag_messages"] == {"/boat0/pose": 5, "/boat1/pose": 7}
    assert set(rep["records"]) == {"boat0", "boat1"}
    # the shore's folder alone holds no boat's records
    code, _ = _run_report(shore, "--out", tmp_path / "shore_only", "--config", cfg)
    assert code == 2 and "no boat's records among" in capsys.readouterr().err


def test_console_script_help_without_ros():
    r = subprocess.run([sys.executable, "-m", "asv_sampling.cli.fleet_report", "--help"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "--clock-tolerance" in r.stdout and "DIR" in r.stdout

"""fleet.runner's verdicts, without a ROS graph: when a boat counts as silent, and when a mission is complete.

The incident these guard against: a report said ``complete: true`` / "all boats finished" while every boat had been
declared silent before its first pose (0 samples each), because a slow start (the simulators discovering /clock on
busy cores) was measured as silence from the first /clock tick.
"""

from __future__ import annotations

from types import SimpleNamespace

from asv_sampling.fleet import runner as fleet_runner
from asv_sampling.fleet.config import load_field, load_fleet
from asv_sampling.fleet.runner import BoatWatch, MissionRunner

SILENCE = 30.0


def _silence(w: BoatWatch, sim_now: float, waited: float) -> str:
    return MissionRunner._silence(w, sim_now, 0.0, waited, SILENCE)


def test_a_boat_not_yet_heard_is_not_silent_before_the_startup_deadline() -> None:
    w = BoatWatch("boat0")
    # 3 s of wall time at x20 is 60 s of mission time: far beyond silence_timeout, yet only a slow start
    assert _silence(w, 60.0, 3.0) == ""
    assert _silence(w, 600.0, fleet_runner.STARTUP_DEADLINE - 0.1) == ""
    # past the wall-clock deadline but not yet silence_timeout of mission time (a paused / slow clock): still waiting
    assert _silence(w, SILENCE - 1.0, fleet_runner.STARTUP_DEADLINE + 5.0) == ""
    reason = _silence(w, 700.0, fleet_runner.STARTUP_DEADLINE + 0.1)
    assert reason.startswith("never heard") and "wall time" in reason


def test_a_heard_boat_is_silent_after_the_timeout_from_its_last_pose() -> None:
    w = BoatWatch("boat1", last_pose_sim=40.0, pose_count=12, first_pose_sim=1.0, first_pose_wall=0.0)
    assert _silence(w, 40.0 + SILENCE, 2.0) == ""
    reason = _silence(w, 40.0 + SILENCE + 0.5, 2.0)
    assert "silent since 40.0 s" in reason and "30.5 s" in reason


def _runner(tmp_path, watches: dict[str, BoatWatch]) -> MissionRunner:
    fleet = load_fleet(None, {"boats": len(watches)})
    r = MissionRunner(fleet, load_field(fleet), tmp_path, record=False, log=lambda s: None)
    r.monitor = SimpleNamespace(boats=watches)  # the verdict reads only what the monitor recorded
    return r


def _done(name: str, samples: int = 5) -> BoatWatch:
    visited = [[0, i] for i in range(samples)]
    return BoatWatch(name, status={"state": "done", "visited": visited}, pose_count=50, last_pose_sim=10.0)


def _silent(name: str, heard: bool) -> BoatWatch:
    w = BoatWatch(name, failed=True)
    if heard:
        w.pose_count, w.last_pose_sim = 8, 4.0
        w.status = {"state": "running", "visited": [[0, 0], [0, 1]]}
        w.fail_reason = "no pose for 31.0 s of mission time (silent since 4.0 s)"
    else:
        w.status = {"state": "running", "visited": []}
        w.fail_reason = "never heard: no pose in the first 31 s of wall time"
    return w


def test_every_boat_silent_is_not_complete(tmp_path) -> None:
    watches = {n: _silent(n, heard=False) for n in ("boat0", "boat1", "boat2")}
    r = _runner(tmp_path, watches)
    outcome = r._outcome()
    assert outcome != "all boats finished" and outcome.startswith("all boats failed")
    assert all(n in outcome for n in watches)
    failures = r._failures()
    assert set(failures) == set(watches) and all(v.startswith("never heard") for v in failures.values())


def test_one_boat_never_started_is_not_complete(tmp_path) -> None:
    watches = {"boat0": _done("boat0"), "boat1": BoatWatch("boat1", status={"state": "done", "visited": []},
                                                           pose_count=0), "boat2": _done("boat2")}
    r = _runner(tmp_path, watches)
    assert r._outcome() == "never started: boat1"
    assert r._failures() == {"boat1": "never heard: no pose received"}


def test_a_boat_failing_mid_mission_leaves_a_complete_mission(tmp_path) -> None:
    watches = {"boat0": _done("boat0"), "boat1": _silent("boat1", heard=True), "boat2": _done("boat2")}
    r = _runner(tmp_path, watches)
    assert r._outcome() == "all boats finished"
    assert list(r._failures()) == ["boat1"] and "silent" in r._failures()["boat1"]

"""The mission recorder's verdicts, without a ROS graph: when a boat is lost, when it rejoins, when a mission ends
and when it is complete.

The incidents these guard against: a report said ``complete: true`` / "all boats finished" while every boat had
been declared silent before its first pose (a slow start measured as silence); and a 10 s autopilot stall that the
bridge survived removed the boat from the mission for good (3 s of wall time at x10 counted as 30 s of silence).
"""

from __future__ import annotations

from asv_sampling.fleet import recorder
from asv_sampling.fleet.loading import load_fleet
from asv_sampling.fleet.recorder import BoatWatch, MissionJudge, silence_reason

LOST = 10.0


def test_a_boat_not_yet_heard_is_not_lost_before_the_startup_deadline() -> None:
    w = BoatWatch("boat0")
    assert silence_reason(w, 3.0, 0.0, LOST) == ""
    assert silence_reason(w, recorder.STARTUP_DEADLINE - 0.1, 0.0, LOST) == ""
    reason = silence_reason(w, recorder.STARTUP_DEADLINE + 0.1, 0.0, LOST)
    assert reason.startswith("never heard") and "wall time" in reason


def test_a_heard_boat_is_lost_after_lost_after_wall_seconds_whatever_the_mission_clock() -> None:
    w = BoatWatch("boat1", last_pose_wall=40.0, last_pose_sim=400.0, pose_count=12, first_pose_wall=1.0)
    assert silence_reason(w, 40.0 + LOST, 0.0, LOST) == ""
    reason = silence_reason(w, 40.0 + LOST + 0.5, 0.0, LOST)
    assert "10.5 s of wall time" in reason and "silent since mission time 400.0 s" in reason


def _judge(n: int) -> MissionJudge:
    j = MissionJudge(load_fleet(None, {"boats": n}), lost_after=LOST, log=lambda s: None)
    j.start(now=0.0)
    return j


def _heard(j: MissionJudge, name: str, wall: float, state: str = "running", samples: int = 3) -> None:
    w = j.boats[name]
    w.pose_count += 1
    w.first_pose_wall = w.first_pose_wall if w.first_pose_wall is not None else wall
    w.last_pose_wall = wall
    w.status = {"state": state, "visited": [[0, i] for i in range(samples)], "samples": samples - 1}


def test_a_lost_boat_rejoins_and_the_mission_waits_for_it_while_others_run() -> None:
    j = _judge(2)
    _heard(j, "boat0", 1.0)
    _heard(j, "boat1", 1.0)
    assert j.step(now=5.0) is None
    _heard(j, "boat0", 12.0)
    assert j.step(now=12.0) is None and j.boats["boat1"].lost and not j.boats["boat0"].lost
    _heard(j, "boat1", 20.0, samples=7)  # the autopilot came back
    assert j.step(now=20.0) is None and not j.boats["boat1"].lost and j.boats["boat1"].times_lost == 1
    _heard(j, "boat0", 25.0, state="done")
    _heard(j, "boat1", 25.0, state="done", samples=9)
    assert j.step(now=25.0) == "all boats finished"
    j.conclude()
    assert j.outcome() == "all boats finished" and j.failures() == {}


def test_a_boat_still_lost_when_the_others_finish_fails_with_its_reason() -> None:
    j = _judge(3)
    for n in ("boat0", "boat1", "boat2"):
        _heard(j, n, 1.0)
    _heard(j, "boat0", 14.0, state="done")
    _heard(j, "boat2", 14.0, state="done")
    assert j.step(now=14.0) == "all boats finished"  # boat1 silent 13 s: lost, nothing else runs
    j.conclude()
    assert j.outcome() == "all boats finished"
    assert list(j.failures()) == ["boat1"] and "silent since" in j.failures()["boat1"]


def test_every_boat_never_heard_is_not_complete() -> None:
    j = _judge(3)
    assert j.step(now=recorder.STARTUP_DEADLINE + 1.0) == "all boats finished"
    j.conclude()
    outcome = j.outcome()
    assert outcome.startswith("all boats failed") and all(n in outcome for n in j.boats)
    assert all(v.startswith("never heard") for v in j.failures().values())


def test_one_boat_never_started_is_not_complete() -> None:
    j = _judge(3)
    _heard(j, "boat0", 1.0, state="done")
    _heard(j, "boat2", 1.0, state="done")
    j.boats["boat1"].status = {"state": "done", "visited": []}
    assert j.step(now=2.0) == "all boats finished"
    assert j.outcome() == "never started: boat1"
    assert j.failures() == {"boat1": "never heard: no pose received"}


def test_time_limit_is_wall_seconds_after_the_clock_started() -> None:
    j = _judge(1)
    _heard(j, "boat0", j.fleet.time_limit)
    assert j.step(now=j.fleet.time_limit) is None
    assert j.step(now=j.fleet.time_limit + 0.5).startswith("time limit")

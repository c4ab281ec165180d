"""BoatMission, the one mission model the simulator and the planner node both drive (no ROS graph here)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from asv_sampling.core.comms import decode_visits, encode_visits
from asv_sampling.core.fields import make_field
from asv_sampling.core.journal import read_journal
from asv_sampling.core.mission import BoatMission, MissionError
from asv_sampling.core.policy import load_theta
from asv_sampling.core.team import simulate_team

SEED = 5


@pytest.fixture(scope="module")
def grid():
    return make_field("gauss_a", (24, 24), seed=3)


@pytest.fixture(scope="module")
def policy():
    return load_theta(None)


def drive(m: BoatMission, start, steps: int, t0: int = 0) -> list[bytes]:
    """What the planner does per pose: sample the target, broadcast if due, decide again."""
    out = []
    if not m.started:
        m.start(start, 0.0)
        m.decide()
    for t in range(t0 + 1, t0 + steps + 1):
        m.sample(None, float(t))
        data = m.broadcast()
        if data is not None:
            out.append(data)
        m.decide()
    return out


def test_one_boat_mission_is_the_simulators_boat(grid, policy):
    m = BoatMission.with_policy(grid, 0, policy, SEED, comm_period=5, horizon=30)
    drive(m, (3, 4), 30)
    sim = simulate_team(grid, "policy", 1, 30, [(3, 4)], seed=SEED, policy=policy, comm_range=0.0)
    assert m.visited == [tuple(c) for c in sim.paths[0].tolist()]
    assert m.end_reason() == "horizon reached"
    assert m.status(0.99)["collected"] == pytest.approx(sim.metrics["total_reward"])


def test_broadcasts_every_k_samples_one_cell_each_start_cell_first(grid, policy):
    m = BoatMission.with_policy(grid, 2, policy, SEED, comm_period=4)
    msgs = [decode_visits(b) for b in drive(m, (10, 10), 12)]
    assert [x.seq for x in msgs] == [0, 1, 2] and all(x.sender == 2 for x in msgs)
    spans = [m.visited[0:5], m.visited[5:9], m.visited[9:13]]
    assert [x.cells for x in msgs] == [list(dict.fromkeys(s)) for s in spans]
    assert m.status(0.99)["messages_sent"] == 3


def test_hear_drops_own_duplicate_unknown_and_bad_cells(grid, policy):
    nav = grid.navigable.copy()
    nav[0, 0] = False
    from asv_sampling.core.grid import Grid

    g = Grid(grid.scores, nav)
    m = BoatMission.with_policy(g, 0, policy, SEED, n_boats=3)
    m.start((5, 5))
    assert m.hear(decode_visits(encode_visits(0, 0, [(1, 1)]))).ignored == "own"
    assert m.hear(decode_visits(encode_visits(7, 0, [(1, 1)]))).ignored == "unknown sender"
    first = m.hear(decode_visits(encode_visits(1, 0, [(1, 1), (0, 0), (1, 2), (1, 1)])))
    assert first.fresh == [(1, 1), (1, 2)] and first.bad == [(0, 0)] and not first.ignored
    assert m.hear(decode_visits(encode_visits(1, 0, [(3, 3)]))).ignored == "duplicate"
    again = m.hear(decode_visits(encode_visits(2, 0, [(1, 2), (2, 2)])))
    assert again.fresh == [(2, 2)]
    values = m.brain.belief.values
    assert values[1, 1] == values[1, 2] == values[2, 2] == 0.0 and values[3, 3] > 0
    assert m.heard == [(1, 1), (1, 2), (2, 2)]


def test_resume_from_the_journal_continues_the_same_mission(grid, policy, tmp_path):
    path = tmp_path / "j.jsonl"
    heard = decode_visits(encode_visits(0, 0, [(20, 20), (20, 21)]))
    whole = BoatMission.with_policy(grid, 1, policy, SEED, comm_period=5)
    whole.hear(heard)
    whole_msgs = drive(whole, (4, 4), 23)

    first = BoatMission.with_policy(grid, 1, policy, SEED, comm_period=5)
    header = first.journal_header(SEED, policy, False, "boat1")
    first.open_journal(str(path), header)
    first.hear(heard)
    sent = drive(first, (4, 4), 12)  # killed after sample 12 (its broadcast at 10 went out)
    first.journal.close()

    again = BoatMission.with_policy(grid, 1, policy, SEED, comm_period=5)
    assert again.resume_journal(str(path), header)
    # the decision made after the last journaled sample is made again, from the journaled RNG state
    assert again.visited == first.visited and again.decisions == first.decisions - 1
    assert again.heard == [(20, 20), (20, 21)] and again.brain.belief.values[20, 20] == 0.0
    again.decide()  # the node decides again after resuming, with the restored RNG state
    sent += drive(again, None, 11, t0=12)
    assert again.visited == whole.visited
    assert sent == whole_msgs  # same messages, same seqs: nothing re-sent, nothing lost


def test_a_crash_between_sample_and_broadcast_sends_it_after_the_restart(grid, policy, tmp_path):
    path = tmp_path / "j.jsonl"
    m = BoatMission.with_policy(grid, 0, policy, SEED, comm_period=5)
    header = m.journal_header(SEED, policy, False, "boat0")
    m.open_journal(str(path), header)
    drive(m, (4, 4), 9)
    m.sample(None, 10.0)  # killed here: sample 10 journaled, its broadcast never published
    m.journal.close()
    r = BoatMission.with_policy(grid, 0, policy, SEED, comm_period=5)
    assert r.resume_journal(str(path), header)
    msg = decode_visits(r.broadcast())
    assert msg.seq == 1 and msg.cells == list(dict.fromkeys(m.visited[6:11]))
    state, _ = read_journal(path)
    assert state.broadcasts == 2 and state.broadcast_t == 10


def test_journals_without_broadcast_instants_still_resume(grid, policy, tmp_path):
    """Format-1 journals of earlier releases recorded only the seq of each broadcast."""
    path = tmp_path / "j.jsonl"
    m = BoatMission.with_policy(grid, 0, policy, SEED, comm_period=5)
    header = m.journal_header(SEED, policy, False, "boat0")
    m.open_journal(str(path), header)
    drive(m, (4, 4), 12)
    m.journal.close()
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    old = [{k: v for k, v in rec.items() if not (rec["kind"] == "broadcast" and k == "t")} for rec in lines]
    path.write_text("".join(json.dumps(rec) + "\n" for rec in old))
    r = BoatMission.with_policy(grid, 0, policy, SEED, comm_period=5)
    assert r.resume_journal(str(path), header)
    assert r.seq == 2 and r.last_broadcast_t == 10 and r.outbox == m.visited[11:]


def test_resume_refuses_a_journal_whose_cells_are_not_navigable(grid, policy, tmp_path):
    from asv_sampling.core.grid import Grid

    path = tmp_path / "j.jsonl"
    m = BoatMission.with_policy(grid, 0, policy, SEED)
    header = m.journal_header(SEED, policy, False, "boat0")
    m.open_journal(str(path), header)
    drive(m, (4, 4), 3)
    m.journal.close()
    nav = grid.navigable.copy()
    nav[m.visited[2]] = False
    r = BoatMission.with_policy(Grid(grid.scores, nav), 0, policy, SEED)
    with pytest.raises(MissionError, match=re.escape(f"journaled cell {m.visited[2]} is not navigable")):
        r.resume_journal(str(path), header)


def test_a_new_prior_never_resurrects_sampled_or_heard_cells(grid, policy):
    m = BoatMission.with_policy(grid, 0, policy, SEED)
    drive(m, (4, 4), 6)
    m.hear(decode_visits(encode_visits(1, 0, [(20, 20)])))
    m.rebase(grid.with_scores(np.ones(grid.shape)))
    values = m.brain.belief.values
    assert all(values[c] == 0.0 for c in (*m.visited, (20, 20)))
    assert values.sum() == pytest.approx(grid.shape[0] * grid.shape[1] - len({*m.visited, (20, 20)}))


def test_arrival_needs_the_target_cell_and_the_radius(grid, policy):
    m = BoatMission.with_policy(grid, 0, policy, SEED, arrival_radius=0.3)
    m.start((4, 4))
    target = m.decide()
    x, y = grid.cell_center(target)
    assert m.reached(x + 0.2, y) and not m.reached(x + 0.45, y)
    assert not m.reached(*grid.cell_center((4, 4)))


def test_journal_records_what_each_sample_collected(grid, policy, tmp_path):
    path = tmp_path / "j.jsonl"
    m = BoatMission.with_policy(grid, 0, policy, SEED)
    m.open_journal(str(path), m.journal_header(SEED, policy, False, "boat0"))
    drive(m, (4, 4), 5)
    state, _ = read_journal(path)
    assert [s.gained for s in state.samples] == m.gains
    assert [s.cell for s in state.samples] == m.visited


def test_measurements_are_recorded_with_their_samples_and_survive_a_restart(grid, policy, tmp_path):
    path = tmp_path / "j.jsonl"
    m = BoatMission.with_policy(grid, 0, policy, SEED)
    header = m.journal_header(SEED, policy, False, "boat0")
    m.open_journal(str(path), header)
    m.start((4, 4), 0.0, value=1.5)  # a reading already there at the start pose
    m.decide()
    m.sample(None, 1.0)  # no reading yet: the first one at or after t = 1 counts
    assert not m.measure(0.5, 9.0, timeout=2.0)  # taken before the sample: not its value
    assert m.measure(1.2, 2.5, timeout=2.0) and not m.measure(1.4, 3.0, timeout=2.0)  # the first one only
    m.decide()
    m.sample(None, 2.0)
    assert not m.measure(4.5, 7.0, timeout=2.0)  # too late: the sample keeps no value
    assert m.values == [1.5, 2.5, None] and m.status(0.99)["values"] == [1.5, 2.5, None]
    m.journal.close()
    r = BoatMission.with_policy(grid, 0, policy, SEED)
    assert r.resume_journal(str(path), header) and r.values == [1.5, 2.5, None]


def test_cli_method_list_is_the_planners_methods():
    from asv_sampling.cli.fleet_mission import PLANNER_METHODS
    from asv_sampling.core.brains import ONLINE
    from asv_sampling.nodes.planner_params import METHODS

    assert PLANNER_METHODS == METHODS == (*ONLINE, "gp_ucb")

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


# --- cumulative broadcasts (a fleet on a real radio, docs/DEPLOY.md) -----------------------------------------------
@pytest.mark.parametrize("method", ["policy", "coordinated", "maxima", "shaping", "lookahead"])
def test_cumulative_broadcasts_make_the_same_decisions_without_loss(grid, policy, method):
    """With no message lost (unlimited range: out of range is lost too), every boat hears the same cells at the same
    instants either way: same paths."""
    from asv_sampling.core.lookahead import LookaheadConfig

    kw = dict(seed=SEED, policy=policy, comm_range=None, comm_period=4)
    if method == "lookahead":
        kw["lookahead"] = LookaheadConfig(rollouts=4, depth=4)
    inc = simulate_team(grid, method, 3, 30, "corners", **kw)
    cum = simulate_team(grid, method, 3, 30, "corners", cumulative=True, **kw)
    assert [p.tolist() for p in cum.paths] == [p.tolist() for p in inc.paths]
    assert cum.total_bytes > inc.total_bytes  # every message repeats the boat's earlier cells


def test_cumulative_broadcasts_reconcile_what_range_or_loss_dropped(grid, policy):
    """Out of range or lost, an increment is gone for good; a cumulative message brings it at the next one heard."""
    kw = dict(seed=SEED, policy=policy, comm_period=3, keep_brains=True)
    for extra in ({"comm_range": 0.25}, {"comm_range": None, "loss": 0.5}):
        inc = simulate_team(grid, "policy", 3, 30, "corners", **kw, **extra)
        cum = simulate_team(grid, "policy", 3, 30, "corners", cumulative=True, **kw, **extra)
        def unheard(team):  # cells a teammate sampled before boat 0's last broadcast instant but boat 0 still values
            b0 = team.brains[0].belief
            return sum(1 for j in (1, 2) for r, c in team.paths[j][:28].tolist() if b0.value((r, c)) > 0)
        assert unheard(cum) < unheard(inc)


def test_a_cumulative_broadcast_repairs_a_lost_one(grid, policy):
    """The receiver that lost message s gets its cells with message s + 1: nothing sent is needed afterwards."""
    a = BoatMission.with_policy(grid, 0, policy, SEED, comm_period=3, cumulative=True)
    b = BoatMission.with_policy(grid, 1, policy, SEED, comm_period=3, cumulative=True)
    sent = drive(a, (3, 3), 9)
    first, second, third = (decode_visits(x) for x in sent)
    assert first.cells == list(dict.fromkeys(a.visited[:4])) and first.position == a.visited[3]
    assert second.cells[: len(first.cells)] == first.cells  # the earlier cells again, in visit order
    b.start((20, 20), 0.0)
    b.hear(third)  # the first two were lost
    assert set(b.heard) == set(a.visited)
    assert b.hear(second).fresh == [] and b.hear(third).ignored == "duplicate"


def test_a_long_cumulative_history_goes_out_in_pages(grid, policy):
    """Beyond max_cells a message holds the newest half and one page of the older cells, in turn."""
    m = BoatMission.with_policy(grid, 0, policy, SEED, comm_period=1, cumulative=True, max_cells=10)
    msgs = [decode_visits(x) for x in drive(m, (12, 12), 120)]
    own = list(dict.fromkeys(m.visited))
    assert len(own) > 30 and all(len(x.cells) <= 10 for x in msgs)
    assert msgs[-1].cells[-5:] == own[-5:]
    pages = []
    for seq in range(-(-(len(own) - 5) // 5)):  # a round of pages of a boat that stopped sampling (held, done)
        m.seq = seq
        pages.append(m._own_cells())
    assert {c for p in pages for c in p} == set(own) and all(p[-5:] == own[-5:] for p in pages)
    with pytest.raises(MissionError, match="max_cells"):
        BoatMission.with_policy(grid, 0, policy, SEED, max_cells=1)


def test_journal_samples_carry_the_boats_wall_time(grid, policy, tmp_path):
    clock = iter(range(1000, 2000))
    m = BoatMission.with_policy(grid, 0, policy, SEED, wall_clock=lambda: float(next(clock)))
    m.open_journal(str(tmp_path / "j"), m.journal_header(SEED, policy, False, "boat0"))
    drive(m, (3, 3), 3)
    state, _ = read_journal(tmp_path / "j")
    assert [s.wall for s in state.samples] == [1000.0, 1001.0, 1002.0, 1003.0]
    assert [s.mission_time for s in state.samples] == [0.0, 1.0, 2.0, 3.0]

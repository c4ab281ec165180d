"""The planner's crash-safe journal: resume exactly, tolerate a torn last line, refuse another mission's file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from asv_sampling.core.journal import Journal, JournalError, read_journal

HEADER = {"boat": 1, "seed": 7, "grid_shape": [5, 6], "theta_hash": "abc123", "horizon": 10}


def test_create_then_resume_restores_samples_heard_and_rng(tmp_path):
    path = tmp_path / "j" / "boat1.jsonl"
    rng = np.random.default_rng([7, 1])
    j, state = Journal.open(path, HEADER)
    assert state.samples == [] and state.heard == []
    j.record_sample((0, 0), t=100.0, mission_time=0.0, decisions=0, heading=0, rng=rng.bit_generator.state)
    rng.random()
    j.record_sample((1, 0), t=101.5, mission_time=1.5, decisions=1, heading=2, rng=rng.bit_generator.state,
                    gained=0.75)
    j.record_heard(0, 3, [(4, 4), (4, 5)])
    j.record_heard(2, 1, [(4, 5), (3, 3)])
    j.record_broadcast(0, 10)
    j.close()

    j2, st = Journal.open(path, HEADER)
    j2.close()
    assert st.visited == [(0, 0), (1, 0)]
    assert [s.mission_time for s in st.samples] == [0.0, 1.5]
    assert st.samples[-1].decisions == 1 and st.samples[-1].heading == 2
    assert [s.gained for s in st.samples] == [None, 0.75]  # what a sample collected survives the restart
    assert st.broadcasts == 1  # own visit messages published: seq 0
    assert st.heard == [(4, 4), (4, 5), (3, 3)]
    assert st.heard_msgs == {(0, 3), (2, 1)}
    restored = np.random.default_rng()
    restored.bit_generator.state = st.samples[-1].rng
    assert restored.random() == rng.random()  # the RNG continues exactly where it was


def test_torn_last_line_is_dropped_and_next_record_starts_clean(tmp_path):
    path = tmp_path / "boat1.jsonl"
    j, _ = Journal.open(path, HEADER)
    j.record_sample((0, 0), 1.0, 0.0, 0)
    j.close()
    with open(path, "ab") as fh:
        fh.write(b'{"kind":"sample","cell":[1,')  # killed mid-write
    state, good = read_journal(path)
    assert state.visited == [(0, 0)]
    j, state = Journal.open(path, HEADER)
    j.record_sample((0, 1), 2.0, 1.0, 1)
    j.close()
    lines = path.read_text().splitlines()
    assert [json.loads(line)["kind"] for line in lines] == ["header", "sample", "sample"]
    assert read_journal(path)[0].visited == [(0, 0), (0, 1)]


def test_torn_header_starts_afresh(tmp_path):
    path = tmp_path / "boat1.jsonl"
    path.write_bytes(b'{"kind":"head')
    j, state = Journal.open(path, HEADER)
    j.close()
    assert state.samples == []
    assert json.loads(path.read_text().splitlines()[0])["seed"] == 7


@pytest.mark.parametrize(
    "key,value", [("seed", 8), ("boat", 2), ("grid_shape", [6, 5]), ("theta_hash", "other")]
)
def test_other_missions_journal_is_refused_naming_the_field(tmp_path, key, value):
    path = tmp_path / "boat1.jsonl"
    Journal.open(path, HEADER)[0].close()
    with pytest.raises(JournalError, match=f"different mission: {key}"):
        Journal.open(path, {**HEADER, key: value})


def test_extra_header_keys_are_not_compared(tmp_path):
    path = tmp_path / "boat1.jsonl"
    Journal.open(path, HEADER)[0].close()
    Journal.open(path, {**HEADER, "horizon": 99})[0].close()


def test_corrupt_middle_line_is_an_error_naming_the_line(tmp_path):
    path = tmp_path / "boat1.jsonl"
    j, _ = Journal.open(path, HEADER)
    j.record_sample((0, 0), 1.0, 0.0, 0)
    j.record_sample((0, 1), 2.0, 1.0, 1)
    j.close()
    lines = path.read_bytes().split(b"\n")
    lines[1] = b"garbage"
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(JournalError, match="line 2 is not valid JSON"):
        read_journal(path)


def test_missing_header_fields_and_wrong_first_record(tmp_path):
    with pytest.raises(JournalError, match="lacks"):
        Journal.open(tmp_path / "a.jsonl", {"boat": 0})
    bad = tmp_path / "b.jsonl"
    bad.write_text('{"kind":"sample","cell":[0,0]}\n')
    with pytest.raises(JournalError, match="line 1 must be the header"):
        read_journal(bad)
    fmt = tmp_path / "c.jsonl"
    fmt.write_text(json.dumps({"kind": "header", "format": 99}) + "\n")
    with pytest.raises(JournalError, match="format"):
        read_journal(fmt)
    bad_rec = tmp_path / "d.jsonl"
    bad_rec.write_text(json.dumps({"kind": "header", "format": 1, **HEADER}) + '\n{"kind":"sample"}\n')
    with pytest.raises(JournalError, match="line 2 .sample. is malformed"):
        read_journal(bad_rec)


def test_records_are_on_disk_before_close(tmp_path):
    """Each record is flushed as written, so a reader (or a restarted process) sees it without close()."""
    path = tmp_path / "boat1.jsonl"
    j, _ = Journal.open(path, HEADER)
    j.record_sample((2, 3), 5.0, 0.0, 0)
    assert read_journal(path)[0].visited == [(2, 3)]
    j.close()

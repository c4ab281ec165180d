"""The house rule of issue 16: no module over 600 lines, every node file and the planner at most 300.

Why a test: files grow one feature at a time; the rule keeps each concept in a file a newcomer can read whole,
and it fails the change that breaks it instead of a later cleanup."""

from __future__ import annotations

from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "asv_sampling"
MODULE_MAX, NODE_MAX = 600, 300


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def test_no_module_over_600_lines():
    big = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py") if (n := _lines(p)) > MODULE_MAX}
    assert not big, f"modules over {MODULE_MAX} lines (split them along their concepts): {big}"


def test_every_node_file_at_most_300_lines():
    big = {p.name: n for p in (PACKAGE / "nodes").glob("*.py") if (n := _lines(p)) > NODE_MAX}
    assert not big, f"node files over {NODE_MAX} lines (move the logic into core/, mavlink/ or fleet/): {big}"

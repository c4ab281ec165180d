"""Incremental multiresolution features against a brute-force slice-and-sum reference."""

from __future__ import annotations

import numpy as np
import pytest

from asv_sampling.core.features import Belief, FeatureLayout, rotation_table
from asv_sampling.core.grid import Grid


def reference_features(values: np.ndarray, nav: np.ndarray, cell, layout: FeatureLayout, scale: float):
    """Straight from the definition: slice each block out of the map and average it."""
    h, w = values.shape
    r, c = cell
    out = []
    for lvl in range(layout.levels):
        side = 3**lvl
        hin, hout = (side - 1) // 2, (3 * side - 1) // 2
        last = lvl == layout.levels - 1
        means, valid, counts = [0.0] * 8, [0.0] * 8, [0] * 8
        dirs = [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)]
        for d, (dr, dc) in enumerate(dirs):
            # unclipped block bounds, half-open
            rows = {-1: (r - hout, r - hin), 0: (r - hin, r + hin + 1), 1: (r + hin + 1, r + hout + 1)}[dr]
            cols = {-1: (c - hout, c - hin), 0: (c - hin, c + hin + 1), 1: (c + hin + 1, c + hout + 1)}[dc]
            if last:
                rows = (-10**9, rows[1]) if dr == -1 else (rows[0], 10**9) if dr == 1 else rows
                cols = (-10**9, cols[1]) if dc == -1 else (cols[0], 10**9) if dc == 1 else cols
            cells = [
                (i, j)
                for i in range(max(rows[0], 0), min(rows[1], h))
                for j in range(max(cols[0], 0), min(cols[1], w))
            ]
            ok = [(i, j) for i, j in cells if nav[i, j]]
            counts[d] = len(ok)
            means[d] = float(np.mean([values[i, j] for i, j in ok])) * scale if ok else 0.0
            if last:
                valid[d] = len(ok) / len(cells) if cells else 0.0
            else:
                valid[d] = len(ok) / side**2
        out += means
        if layout.validity:
            out += valid
        if layout.contrast:
            seen = [m for m, n in zip(means, counts, strict=True) if n > 0]
            lo, hi = (min(seen), max(seen)) if seen else (0.0, 0.0)
            tol = 0.0 if lvl == 0 and not last else 1e-12 * scale  # ring 0 is exact (read from the belief)
            out += [(m - lo) / (hi - lo) if n > 0 and hi - lo > tol else 0.0
                    for m, n in zip(means, counts, strict=True)]
    if layout.validity:
        out.append(1.0)
    return np.array(out)


def _random_grid(rng, h, w, land=0.2):
    scores = rng.random((h, w)) ** 3
    nav = rng.random((h, w)) > land
    nav[h // 2, w // 2] = True
    return Grid(scores, nav)


@pytest.mark.parametrize("layout", [FeatureLayout("multires", 3), FeatureLayout("multires", 4, contrast=True),
                                    FeatureLayout.legacy24(), FeatureLayout("multires", 1)])
def test_features_match_brute_force_with_edges_masks_and_zeroing(layout):
    rng = np.random.default_rng(7)
    for h, w in ((13, 29), (40, 17), (5, 5)):
        grid = _random_grid(rng, h, w)
        belief = Belief(grid, layout)
        nav = grid.navigable
        cells = [(0, 0), (h - 1, w - 1), (0, w - 1), (h // 2, w // 2)] + [
            (int(rng.integers(h)), int(rng.integers(w))) for _ in range(6)
        ]
        for rnd in range(3):
            for cell in cells:
                got = belief.features(cell)
                ref = reference_features(belief.values, nav, cell, layout, belief.scale)
                np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12, err_msg=f"{(h, w)} {cell} round {rnd}")
            # zero a random batch (single and many), features must follow
            for _ in range(15):
                belief.zero((int(rng.integers(h)), int(rng.integers(w))))
            belief.zero_many(rng.integers(0, [h, w], size=(20, 2)))
        assert belief.remaining() == pytest.approx(belief.values.sum(), abs=1e-9)


def test_off_map_and_land_are_explicit_not_silent_zeros():
    scores = np.ones((9, 9))
    nav = np.ones((9, 9), bool)
    nav[5, 4] = False  # land just north of the centre
    b = Belief(Grid(scores, nav), FeatureLayout("multires", 2))
    f = b.features((4, 4))
    assert f[2] == 0.0 and f[8 + 2] == 0.0  # N neighbour: land -> mean 0 AND validity 0
    assert f[0] == 1.0 and f[8 + 0] == 1.0  # E neighbour: water
    corner = b.features((0, 0))
    assert corner[8 + 6] == 0.0 and corner[8 + 4] == 0.0  # S and W are off the map
    assert corner[6] == 0.0
    assert corner[-1] == 1.0  # bias


def test_zero_is_idempotent_and_reports_removed_value():
    grid = Grid(np.arange(12, dtype=float).reshape(3, 4))
    b = Belief(grid)
    assert b.zero((2, 3)) == 11.0
    assert b.zero((2, 3)) == 0.0
    assert b.value((2, 3)) == 0.0
    with pytest.raises(ValueError, match="outside"):
        b.zero((3, 0))
    with pytest.raises(ValueError):
        b.values[0, 0] = 5.0  # read-only view
    c = b.copy()
    c.zero((0, 1))
    assert b.value((0, 1)) == 1.0 and c.value((0, 1)) == 0.0
    assert c.features((1, 1))[6] == 0.0 and b.features((1, 1))[6] > 0.0  # (0, 1) is the S neighbour of (1, 1)


def test_scale_makes_features_unit_free():
    rng = np.random.default_rng(3)
    g = _random_grid(rng, 20, 20)
    f1 = Belief(g).features((5, 7))
    f2 = Belief(g.with_scores(g.scores * 1000.0)).features((5, 7))
    np.testing.assert_allclose(f1, f2, rtol=1e-12)


def test_rotation_table_turns_rings_and_keeps_bias():
    layout = FeatureLayout("multires", 2)
    perm = rotation_table(layout)
    phi = np.arange(layout.n_features(), dtype=float)
    turned = phi[perm[2]]  # 90 degrees counter-clockwise: entry 0 (E) now reads world N (2)
    assert turned[0] == 2 and turned[8] == 10 and turned[16] == 18 and turned[-1] == phi[-1]
    assert sorted(perm[5]) == list(range(layout.n_features()))


def test_layout_validation_and_dict_round_trip():
    assert FeatureLayout.from_dict(FeatureLayout("multires", 6).to_dict()) == FeatureLayout("multires", 6)
    assert FeatureLayout.legacy24().n_features() == 24
    assert FeatureLayout("multires", 5).n_features() == 81
    assert FeatureLayout("multires", 5, True).n_features() == 121
    assert FeatureLayout.from_dict({"kind": "multires", "levels": 2, "contrast": True}).contrast
    with pytest.raises(ValueError, match="unknown field"):
        FeatureLayout.from_dict({"kind": "multires", "levels": 2, "colour": 1})
    with pytest.raises(ValueError, match="contrast"):
        FeatureLayout("legacy24", 3, True)
    with pytest.raises(ValueError, match="unknown feature layout"):
        FeatureLayout("daisy", 3)
    with pytest.raises(ValueError, match="levels"):
        FeatureLayout("multires", 0)
    with pytest.raises(ValueError, match="exactly 3"):
        FeatureLayout("legacy24", 4)
    with pytest.raises(ValueError, match="missing field 'kind'"):
        FeatureLayout.from_dict({"levels": 3})

"""Held-out field families (experiments/families.py): seeded, scaled like the training fields, land scores 0, one
water body; the 64-cell mog and bathy fields keep the streams eval_coordination has always used."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from asv_sampling.core.fields import mixture_of_gaussians
from asv_sampling.experiments.families import FAMILIES, HELD_OUT, HELD_OUT_SEED, family_field


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_a_family_field_is_seeded_scaled_and_one_water_body(family):
    a, again, other = family_field(family, 40, 0), family_field(family, 40, 0), family_field(family, 40, 1)
    assert np.array_equal(a.scores, again.scores) and np.array_equal(a.navigable, again.navigable)
    assert not np.array_equal(a.scores, other.scores)
    s = a.scores
    assert np.isfinite(s).all() and s.min() >= 0.0 and s.max() == pytest.approx(1.0, abs=0.05)
    assert not s[~a.navigable].any(), "land must score 0"
    _, n = ndimage.label(a.navigable, structure=[[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    assert n == 1 and a.navigable.mean() > 0.5


def test_the_64_cell_mog_field_is_the_one_eval_coordination_always_used():
    rng = np.random.default_rng([HELD_OUT_SEED, 1, 3])
    k = int(rng.integers(2, 25))
    want = mixture_of_gaussians((64, 64), rng, n_components=k, width_range=(0.005, 0.18), log_widths=True)
    assert np.array_equal(family_field("mog", 64, 3).scores, want)
    assert set(HELD_OUT) < set(FAMILIES) and "mog" not in HELD_OUT
    with pytest.raises(ValueError, match="unknown field family 'reef'"):
        family_field("reef", 32, 0)

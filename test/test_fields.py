"""Seeded field generators: the paper's five distributions, the shipped files, reproducibility."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy import ndimage

from asv_sampling.core import fields
from asv_sampling.core.fields import (
    PAPER_DISTRIBUTIONS,
    REEF_EXPRESSION,
    REEF_IMAGE_SEED,
    REEF_IMAGE_SHAPE,
    FieldError,
    builtin_field_path,
    demo_bay,
    make_field,
    mixture_of_gaussians,
    reef_rgb_image,
    trim_window,
    write_builtin_fields,
)
from asv_sampling.core.scoremaps import load_scoremap

SMALL = (48, 40)  # non-square catches row/col mix-ups


@pytest.fixture(scope="module")
def small_fields():
    return {name: make_field(name, SMALL, seed=3) for name in PAPER_DISTRIBUTIONS}


def test_registry_shapes_scale_and_geometry(small_fields):
    assert PAPER_DISTRIBUTIONS == ("gauss_a", "gauss_b", "reef", "diffusion", "diffusion_trimmed")
    for name, g in small_fields.items():
        assert g.shape == SMALL, name
        assert g.scores.max() == pytest.approx(1.0), name  # the training scale
        assert g.scores.min() >= 0 and g.navigable.all(), name
        assert name in g.source
    g = make_field("gauss_a", (10, 12), seed=1, resolution=5.0, geo_origin=(13.19, -59.64))
    assert g.resolution == 5.0 and g.geo_origin == (13.19, -59.64) and g.origin == (0.0, 0.0)


def test_same_seed_same_field_other_seed_other_field(small_fields):
    for name in PAPER_DISTRIBUTIONS:
        again = make_field(name, SMALL, seed=3)
        assert np.array_equal(again.scores, small_fields[name].scores), name
        other = make_field(name, SMALL, seed=4)
        assert not np.array_equal(other.scores, small_fields[name].scores), name
    g1 = make_field("gauss_b", SMALL, seed=np.random.default_rng(9))
    g2 = make_field("gauss_b", SMALL, seed=np.random.default_rng(9))
    assert np.array_equal(g1.scores, g2.scores)


def test_unknown_name_and_bad_arguments():
    with pytest.raises(
        FieldError,
        match=r"unknown field 'gauss_c'; valid: gauss_a, gauss_b, reef, diffusion, diffusion_trimmed",
    ):
        make_field("gauss_c")
    with pytest.raises(FieldError, match=r"shape must be positive, got \(0, 5\)"):
        make_field("reef", (0, 5))
    with pytest.raises(FieldError, match=r"seed must be an int or a numpy Generator, got 1\.5"):
        make_field("gauss_a", seed=1.5)
    with pytest.raises(FieldError, match=r"fraction must be in \(0, 1\], got 0"):
        trim_window(np.ones((4, 4)), 0)


def _hotspots(scores: np.ndarray) -> int:
    """Local maxima above 0.2 of the peak: the hotspot count of a mixture."""
    peaks = (scores == ndimage.maximum_filter(scores, size=3)) & (scores > 0.2 * scores.max())
    return int(ndimage.label(peaks)[1])


def test_gauss_a_broad_and_few_gauss_b_narrow_and_many():
    a = [make_field("gauss_a", (64, 64), seed=s).scores for s in range(8)]
    b = [make_field("gauss_b", (64, 64), seed=s).scores for s in range(8)]
    assert np.mean([_hotspots(x) for x in a]) < np.mean([_hotspots(x) for x in b])
    # broad hotspots leave much of the map warm; narrow ones leave it mostly cold
    assert np.mean([(x > 0.2).mean() for x in a]) > 2 * np.mean([(x > 0.2).mean() for x in b])


def test_mixture_of_gaussians_unchanged_contract():
    rng = np.random.default_rng(0)
    f = mixture_of_gaussians((20, 30), rng, n_components=1, width_range=(0.1, 0.1), weight_range=(1, 1))
    assert f.shape == (20, 30) and f.max() == pytest.approx(1.0)
    r, c = np.unravel_index(np.argmax(f), f.shape)
    assert f[r, c] >= f[max(r - 1, 0), c] and f[r, c] >= f[r, max(c - 1, 0)]
    with pytest.raises(ValueError, match="n_components must be >= 1"):
        mixture_of_gaussians((5, 5), rng, n_components=0)


def test_reef_through_band_expression_path(tmp_path):
    """make_field('reef') == the same synthetic image written as PNG and scored by the image loader."""
    shape = (30, 26)
    rgb = reef_rgb_image(shape, np.random.default_rng(5))
    assert rgb.dtype == np.uint8 and rgb.shape == (30, 26, 3)
    assert cv2.imwrite(str(tmp_path / "reef.png"), rgb[:, :, ::-1].copy())
    loaded = load_scoremap(tmp_path / "reef.png", expression=REEF_EXPRESSION, normalize=True)
    assert np.array_equal(loaded.scores, make_field("reef", shape, seed=5).scores)


def test_reef_scores_coral_over_sand_and_deep_water():
    rgb = reef_rgb_image((64, 64), np.random.default_rng(0)).astype(float)
    scores = np.flipud(make_field("reef", (64, 64), seed=0).scores)  # back to image order
    r, b = rgb[..., 0], rgb[..., 2]
    deep = b > r + 40
    coral = r > b + 35
    assert deep.any() and coral.any()
    assert scores[coral].mean() > 0.5 and scores[deep].max() == 0.0


def test_shipped_reef_image_matches_generator():
    shipped = cv2.imread(str(builtin_field_path("reef_rgb.png")), cv2.IMREAD_UNCHANGED)
    assert shipped is not None, "config/fields/reef_rgb.png missing: python -m asv_sampling.core.fields"
    made = reef_rgb_image(REEF_IMAGE_SHAPE, np.random.default_rng(REEF_IMAGE_SEED))
    diff = np.abs(shipped[:, :, ::-1].astype(int) - made)
    # libm differences across machines may move a rare pixel by one level; nothing more
    assert diff.max() <= 1 and (diff > 0).mean() < 1e-3


def test_diffusion_is_a_spreading_pattern():
    g = make_field("diffusion", (128, 128), seed=0).scores
    # patches with fronts: a good part of the map is still bare, a good part is grown
    assert 0.1 < (g > 0.2).mean() < 0.9
    assert (g < 0.05).mean() > 0.1
    # labyrinth inside the patches: many sign changes of the gradient along rows
    assert (np.diff(np.sign(np.diff(g, axis=1)), axis=1) != 0).mean() > 0.05


def test_diffusion_trimmed_is_a_zoom_into_diffusion():
    rng = np.random.default_rng(7)
    full = fields._gray_scott((128, 128), rng, fields.GS_STEPS)
    r0, c0, th, tw = trim_window(full, 0.5)
    assert (th, tw) == (64, 64)
    expected = fields._unit_max(fields._resize(full[r0 : r0 + th, c0 : c0 + tw], (64, 64)))
    assert np.allclose(make_field("diffusion_trimmed", (64, 64), seed=7).scores, expected)
    # same seed, same underlying simulation as (d)
    assert np.allclose(make_field("diffusion", (128, 128), seed=7).scores, full)
    # the chosen window is the richest candidate
    mass = full[r0 : r0 + th, c0 : c0 + tw].sum()
    assert mass >= full[:th, :tw].sum() and mass >= full[-th:, -tw:].sum()


def test_trim_window_picks_the_rich_corner():
    f = np.zeros((20, 20))
    f[15:, 15:] = 1.0
    r0, c0, th, tw = trim_window(f, 0.25)
    assert (th, tw) == (5, 5) and f[r0 : r0 + th, c0 : c0 + tw].sum() == 25


def test_demo_bay_shape_geometry_and_connectivity():
    g = demo_bay()
    assert g.shape == (40, 40) and g.resolution == 5.0 and g.geo_origin == (13.19, -59.64)
    land = ~g.navigable
    assert 0.05 < land.mean() < 0.3
    assert land[:, -1].all()  # coastline strip along the east edge
    assert land[:, :30].any()  # the island, away from the coast
    assert ndimage.label(g.navigable)[1] == 1  # every water cell reachable
    assert (g.scores[land] == 0).all() and g.scores.max() == pytest.approx(1.0)
    assert _hotspots(g.scores) >= 2


def test_shipped_demo_bay_equals_function(tmp_path):
    shipped = load_scoremap(builtin_field_path("demo_bay.npz"))
    made = demo_bay()
    assert np.array_equal(shipped.navigable, made.navigable)
    np.testing.assert_allclose(shipped.scores, made.scores, rtol=0, atol=1e-12)  # exp() may differ by an ulp
    assert (shipped.resolution, shipped.origin, shipped.geo_origin) == (
        made.resolution,
        made.origin,
        made.geo_origin,
    )
    written = write_builtin_fields(tmp_path)
    assert sorted(p.name for p in written) == ["demo_bay.npz", "reef_rgb.png"]
    again = load_scoremap(tmp_path / "demo_bay.npz")
    assert np.array_equal(again.scores, made.scores)


def test_log_widths_are_seeded_and_favour_narrow_hotspots():
    from asv_sampling.core.fields import mixture_of_gaussians

    a = mixture_of_gaussians((64, 64), np.random.default_rng(4), 12, (0.005, 0.18), log_widths=True)
    b = mixture_of_gaussians((64, 64), np.random.default_rng(4), 12, (0.005, 0.18), log_widths=True)
    u = mixture_of_gaussians((64, 64), np.random.default_rng(4), 12, (0.005, 0.18))
    assert np.array_equal(a, b) and a.max() == pytest.approx(1.0)
    # narrow hotspots leave most of the map near zero: far more empty cells than uniform widths give
    assert (a < 0.01).mean() > (u < 0.01).mean()

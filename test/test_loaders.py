"""Scoremap loaders: each format read correctly, each rejection a clear message naming file/field/value."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from asv_sampling.core.grid import GridError
from asv_sampling.core.scoremaps import (
    BandExpression,
    LoaderError,
    bathymetry_scores,
    evaluate_band_expression,
    load_bathymetry,
    load_scoremap,
    nav2_occupancy,
    save_npz,
)


def _write_rgb(path: Path, rgb: np.ndarray) -> Path:
    """Write an RGB(A) array (row 0 = north) the way an aerial image is stored; OpenCV wants BGR(A)."""
    arr = np.ascontiguousarray(rgb[..., [2, 1, 0, 3][: rgb.shape[2]]])
    assert cv2.imwrite(str(path), arr)
    return path


def _rgb(h: int = 6, w: int = 8, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3)).astype(np.uint8)


# --- .npy / .npz ------------------------------------------------------------------------------------------


def test_npy_round_trip_and_geometry(tmp_path):
    scores = np.random.default_rng(1).random((5, 7))
    np.save(tmp_path / "s.npy", scores)
    g = load_scoremap(tmp_path / "s.npy", resolution=2.5, origin=(10, -4), geo_origin=(13.19, -59.64))
    assert np.array_equal(g.scores, scores)  # grid order kept, no flip for arrays
    assert g.resolution == 2.5 and g.origin == (10.0, -4.0) and g.geo_origin == (13.19, -59.64)
    assert g.navigable.all()
    assert g.source == str(tmp_path / "s.npy")


def test_npy_with_mask_file(tmp_path):
    np.save(tmp_path / "s.npy", np.ones((3, 4)))
    mask = np.ones((3, 4), bool)
    mask[0, 0] = False
    np.save(tmp_path / "m.npy", mask)
    g = load_scoremap(tmp_path / "s.npy", mask=tmp_path / "m.npy")
    assert not g.navigable[0, 0] and g.scores[0, 0] == 0 and g.navigable.sum() == 11
    np.save(tmp_path / "bad.npy", np.ones((4, 3), bool))
    with pytest.raises(
        LoaderError, match=r"mask .*bad\.npy has shape \(4, 3\), the scores have shape \(3, 4\)"
    ):
        load_scoremap(tmp_path / "s.npy", mask=tmp_path / "bad.npy")


def test_npz_full_and_save_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    nav = rng.random((6, 5)) > 0.2
    path = tmp_path / "f.npz"
    np.savez(
        path,
        scores=rng.random((6, 5)),
        navigable=nav,
        resolution=3.0,
        origin=[1.0, 2.0],
        geo_origin=[13.2, -59.6],
    )
    g = load_scoremap(path)
    assert g.resolution == 3.0 and g.origin == (1.0, 2.0) and g.geo_origin == (13.2, -59.6)
    assert np.array_equal(g.navigable, nav) and (g.scores[~nav] == 0).all()
    save_npz(g, tmp_path / "again.npz")
    g2 = load_scoremap(tmp_path / "again.npz")
    assert np.array_equal(g2.scores, g.scores) and np.array_equal(g2.navigable, g.navigable)
    assert (g2.resolution, g2.origin, g2.geo_origin) == (g.resolution, g.origin, g.geo_origin)
    # caller's geometry overrides the file's
    assert load_scoremap(path, resolution=0.5).resolution == 0.5


def test_npz_missing_scores_named(tmp_path):
    np.savez(tmp_path / "x.npz", score=np.ones((2, 2)))
    with pytest.raises(LoaderError, match=r"x\.npz: missing array 'scores'.*present: \['score'\]"):
        load_scoremap(tmp_path / "x.npz")


def test_npz_rejections(tmp_path):
    np.savez(tmp_path / "m.npz", scores=np.ones((2, 3)), navigable=np.ones((3, 2), bool))
    with pytest.raises(
        LoaderError, match=r"m\.npz: array 'navigable' has shape \(3, 2\), 'scores' has shape \(2, 3\)"
    ):
        load_scoremap(tmp_path / "m.npz")
    np.savez(tmp_path / "r.npz", scores=np.ones((2, 3)), resolution=-1.0)
    with pytest.raises(LoaderError, match=r"r\.npz: resolution must be > 0, got -1\.0"):
        load_scoremap(tmp_path / "r.npz")
    np.savez(tmp_path / "o.npz", scores=np.ones((2, 3)), origin=[1.0, 2.0, 3.0])
    with pytest.raises(LoaderError, match=r"o\.npz: origin must be a list of 2 numbers"):
        load_scoremap(tmp_path / "o.npz")
    np.savez(tmp_path / "g.npz", scores=np.ones((2, 3)), geo_origin=[95.0, 0.0])
    with pytest.raises(
        LoaderError, match=r"g\.npz: geo_origin must be \[lat, lon\] in degrees, got \[95\.0, 0\.0\]"
    ):
        load_scoremap(tmp_path / "g.npz")
    np.savez(tmp_path / "u.npz", scores=np.ones((2, 3)), colour=np.ones(3))
    with pytest.raises(LoaderError, match=r"u\.npz: unknown array 'colour'"):
        load_scoremap(tmp_path / "u.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(LoaderError, match=r"junk\.npz: cannot be read"):
        load_scoremap(tmp_path / "junk.npz")


@pytest.mark.parametrize(
    "scores, pattern",
    [
        (
            np.array([[1.0, np.nan]]),
            r"scores contain 1 non-finite value\(s\) \(NaN/inf\), first at \[row 0, col 1\] = nan",
        ),
        (np.array([[1.0, np.inf]]), r"scores contain 1 non-finite value\(s\).*= inf"),
        (np.array([[1.0, -0.5]]), r"scores must be >= 0; 1 negative, first at \[row 0, col 1\] = -0\.5"),
        (np.zeros((0, 3)), r"scores is empty"),
        (np.ones(4), r"scores must be a 2-D array, got shape \(4,\)"),
    ],
)
def test_npy_bad_values_named(tmp_path, scores, pattern):
    np.save(tmp_path / "bad.npy", scores)
    with pytest.raises(GridError, match=r"bad\.npy: " + pattern):
        load_scoremap(tmp_path / "bad.npy")


def test_no_navigable_cell_named(tmp_path):
    np.savez(tmp_path / "land.npz", scores=np.ones((2, 2)), navigable=np.zeros((2, 2), bool))
    with pytest.raises(GridError, match=r"land\.npz: no navigable cell in the 2x2 grid"):
        load_scoremap(tmp_path / "land.npz")


def test_missing_file_unknown_extension_bad_option(tmp_path):
    with pytest.raises(LoaderError, match=r"nope\.npy: scoremap file does not exist"):
        load_scoremap(tmp_path / "nope.npy")
    (tmp_path / "f.csv").write_text("1,2")
    with pytest.raises(LoaderError, match=r"f\.csv: unknown scoremap extension '\.csv'; known: \.npy"):
        load_scoremap(tmp_path / "f.csv")
    np.save(tmp_path / "s.npy", np.ones((2, 2)))
    with pytest.raises(
        LoaderError, match=r"option 'expression' does not apply to load_npy \(\.npy\); valid: "
    ):
        load_scoremap(tmp_path / "s.npy", expression="r")
    with pytest.raises(LoaderError, match=r"option kind must be one of scores, bathymetry, got 'depth'"):
        load_scoremap(tmp_path / "s.npy", kind="depth")


def test_normalize_option(tmp_path):
    np.save(tmp_path / "s.npy", np.array([[0.0, 2.0], [4.0, 1.0]]))
    assert load_scoremap(tmp_path / "s.npy", normalize=True).scores.max() == 1.0
    assert load_scoremap(tmp_path / "s.npy").scores.max() == 4.0


# --- band expressions ------------------------------------------------------------------------------------


def test_band_expression_arithmetic_and_functions():
    r = np.array([[10.0, 20.0]])
    g = np.array([[30.0, 20.0]])
    out = evaluate_band_expression("(g - r) / (g + r + 1e-6)", {"r": r, "g": g})
    assert np.allclose(out, [[0.5, 0.0]])
    out = evaluate_band_expression(
        "where(g > r, sqrt(g), clip(r / 10, 0, 1)) + abs(-1) * 0", {"r": r, "g": g}
    )
    assert np.allclose(out, [[np.sqrt(30.0), 1.0]])
    assert np.allclose(evaluate_band_expression("maximum(r, g) - minimum(r, g)", {"r": r, "g": g}), [[20, 0]])
    assert np.allclose(evaluate_band_expression("2 ** 3 + 0 * r", {"r": r}), [[8, 8]])
    assert np.allclose(evaluate_band_expression("1 < g <= 20 and not r > 15", {"r": r, "g": g}), [[0, 0]])
    assert evaluate_band_expression("3", {"r": r}).shape == (1, 2)  # constants fill the image


@pytest.mark.parametrize(
    "expr, pattern",
    [
        ("(g - r", r"syntax error at column"),
        ("__import__('os')", r"unknown function '__import__'"),
        ("__import__('os').system('true')", r"unknown function \"__import__\('os'\)\.system\""),
        ("r.__class__", r"Attribute .* is not allowed"),
        ("[r, g]", r"List .* is not allowed"),
        ("r if g else b", r"IfExp .* is not allowed"),
        ("lambda: 1", r"Lambda .* is not allowed"),
        ("'abc'", r"constant 'abc' is not a number"),
        ("clip(r, 0)", r"function 'clip' takes 3 argument\(s\), got 2"),
        ("sqrt(x=r)", r"function 'sqrt' takes no keyword arguments"),
        ("r // 2", r"operator FloorDiv is not allowed"),
        ("r & g", r"operator BitAnd is not allowed"),
        ("sqrt", r"function 'sqrt' used without a call"),
        ("1e999 * r", r"is not a finite float"),
        ("", r"must be a non-empty string"),
        ("-" * 1500 + "r", r"nested more than 64 levels deep"),
        ("r" * 2001, r"is 2001 characters long \(at most 2000\)"),
    ],
)
def test_band_expression_rejections(expr, pattern):
    with pytest.raises(LoaderError, match=pattern):
        BandExpression(expr, "img.png")


def test_band_expression_runtime_rejections():
    r = np.array([[1.0, 0.0]])
    with pytest.raises(LoaderError, match=r"unknown band 'nir'; bands of this image: r"):
        evaluate_band_expression("nir - r", {"r": r}, source="x.tif")
    with pytest.raises(LoaderError, match=r"'1 / r' gives 1 non-finite value\(s\).*\[row 0, col 1\]"):
        evaluate_band_expression("1 / r", {"r": r})
    with pytest.raises(
        LoaderError, match=r"'r - 1' gives 1 negative value\(s\) \(min -1\).*clip_negative=True"
    ):
        evaluate_band_expression("r - 1", {"r": r})
    assert np.array_equal(evaluate_band_expression("r - 1", {"r": r}, clip_negative=True), [[0.0, 0.0]])


# --- images -----------------------------------------------------------------------------------------------


def test_png_rgb_bands_and_north_up_flip(tmp_path):
    rgb = _rgb()
    path = _write_rgb(tmp_path / "a.png", rgb)
    g = load_scoremap(path, expression="r + 0 * g")
    assert np.array_equal(g.scores, np.flipud(rgb[:, :, 0]).astype(float))  # image row 0 -> grid row H-1
    assert np.array_equal(load_scoremap(path, band_expression="r + 0 * g").scores, g.scores)  # alias
    with pytest.raises(LoaderError, match=r"a\.png: give either expression or band_expression, not both"):
        load_scoremap(path, expression="r", band_expression="g")
    g = load_scoremap(path, expression="b2 * 2")  # b0..bN alias the file's bands in order
    assert np.array_equal(g.scores, 2 * np.flipud(rgb[:, :, 2]).astype(float))
    g = load_scoremap(path, expression="(g - r) / (g + r + 1e-6)", clip_negative=True, resolution=4.0)
    rr, gg = (np.flipud(rgb[:, :, i]).astype(float) for i in (0, 1))
    assert np.allclose(g.scores, np.maximum((gg - rr) / (gg + rr + 1e-6), 0)) and g.resolution == 4.0


def test_image_negative_refused_unless_clipped(tmp_path):
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[..., 0] = 100  # red > green everywhere
    path = _write_rgb(tmp_path / "red.png", rgb)
    with pytest.raises(
        LoaderError, match=r"red\.png: band expression 'g - r' gives 4 negative value\(s\) \(min -100\)"
    ):
        load_scoremap(path, expression="g - r")
    assert load_scoremap(path, expression="g - r", clip_negative=True).scores.max() == 0.0


def test_grayscale_default_and_jpeg(tmp_path):
    gray = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    assert cv2.imwrite(str(tmp_path / "g.png"), gray)
    assert np.array_equal(load_scoremap(tmp_path / "g.png").scores, np.flipud(gray).astype(float))
    assert cv2.imwrite(str(tmp_path / "c.jpg"), np.full((8, 8, 3), 200, np.uint8))
    g = load_scoremap(tmp_path / "c.jpg", expression="(r + g + b) / 3")
    assert g.shape == (8, 8) and np.allclose(g.scores, 200, atol=3)
    with pytest.raises(
        LoaderError, match=r"c\.jpg: expression is required for a 3-band image; bands: r, g, b"
    ):
        load_scoremap(tmp_path / "c.jpg")


def test_alpha_and_mask_image_navigability(tmp_path):
    rgba = np.full((3, 4, 4), 255, np.uint8)
    rgba[0, 0, 3] = 0  # transparent north-west pixel
    path = _write_rgb(tmp_path / "a.png", rgba)
    g = load_scoremap(path, expression="r / 255", alpha_navigable=True)
    assert not g.navigable[2, 0] and g.navigable.sum() == 11  # north-west = top row of the grid
    mask = np.full((3, 4), 255, np.uint8)
    mask[2, 3] = 0  # image south-east
    assert cv2.imwrite(str(tmp_path / "m.png"), mask)
    g = load_scoremap(path, expression="r / 255", alpha_navigable=True, mask=tmp_path / "m.png")
    assert not g.navigable[2, 0] and not g.navigable[0, 3] and g.navigable.sum() == 10
    rgb = _write_rgb(tmp_path / "rgb.png", _rgb(3, 4))
    with pytest.raises(LoaderError, match=r"rgb\.png: alpha_navigable=True but the image has no alpha band"):
        load_scoremap(rgb, expression="r", alpha_navigable=True)
    assert cv2.imwrite(str(tmp_path / "small.png"), np.ones((2, 2), np.uint8))
    with pytest.raises(
        LoaderError, match=r"mask .*small\.png has shape \(2, 2\), the scores have shape \(3, 4\)"
    ):
        load_scoremap(rgb, expression="r", mask=tmp_path / "small.png")


def test_multispectral_tiff(tmp_path):
    rng = np.random.default_rng(3)
    rgbn = rng.integers(1, 4000, (5, 6, 4)).astype(np.uint16)
    path = _write_rgb(tmp_path / "ms.tif", rgbn)
    g = load_scoremap(
        path, expression="(nir - r) / (nir + r)", band_names=["r", "g", "b", "nir"], clip_negative=True
    )
    r, n = (np.flipud(rgbn[:, :, i]).astype(float) for i in (0, 3))
    assert np.allclose(g.scores, np.maximum((n - r) / (n + r), 0))
    pages = [rng.integers(0, 255, (4, 5)).astype(np.uint8) for _ in range(6)]
    assert cv2.imwritemulti(str(tmp_path / "stack.tiff"), pages)
    g = load_scoremap(tmp_path / "stack.tiff", expression="b5 + b0")
    assert np.array_equal(g.scores, np.flipud(pages[5].astype(float) + pages[0]))
    with pytest.raises(LoaderError, match=r"unknown band 'r'; bands of this image: b0, b1, b2, b3, b4, b5"):
        load_scoremap(tmp_path / "stack.tiff", expression="r")
    with pytest.raises(LoaderError, match=r"band_names \['x'\] must name each of the image's 6 band\(s\)"):
        load_scoremap(tmp_path / "stack.tiff", expression="x", band_names=["x"])
    f32 = rng.random((3, 3)).astype(np.float32)
    assert cv2.imwrite(str(tmp_path / "f.tif"), f32)
    assert np.allclose(load_scoremap(tmp_path / "f.tif").scores, np.flipud(f32))


def test_unreadable_image_named(tmp_path):
    (tmp_path / "broken.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(LoaderError, match=r"broken\.png: cannot be read as an image by OpenCV"):
        load_scoremap(tmp_path / "broken.png", expression="r")


# --- nav2 map_server YAML ---------------------------------------------------------------------------------


def _nav2(tmp_path: Path, doc: dict, img: np.ndarray | None = None, name: str = "map.yaml") -> Path:
    if img is not None:
        (tmp_path / "maps").mkdir(exist_ok=True)
        assert cv2.imwrite(str(tmp_path / "maps" / "map.pgm"), img)
    path = tmp_path / "maps" / name
    path.write_text(yaml.safe_dump(doc))
    return path


def _reference_nav2_trinary(value: np.ndarray, negate: bool, occ_t: float, free_t: float) -> np.ndarray:
    """nav2's rule written out per pixel, independently of the vectorised loader."""
    out = np.empty(value.shape, int)
    for idx, v in np.ndenumerate(value):
        p = v / 255.0 if negate else (255.0 - v) / 255.0
        out[idx] = 100 if p > occ_t else (0 if p < free_t else -1)
    return out


@pytest.mark.parametrize("negate", [0, 1])
def test_nav2_yaml_thresholds_match_nav2(tmp_path, negate):
    img = np.arange(256, dtype=np.uint8)[None, :].repeat(3, 0)  # every grey level
    img[0, :3] = [0, 254, 255]
    doc = {
        "image": "map.pgm",
        "resolution": 0.5,
        "origin": [-2.0, 3.0, 0.0],
        "negate": negate,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "geo_origin": [13.19, -59.64],
    }
    g = load_scoremap(_nav2(tmp_path, doc, img))
    expected = _reference_nav2_trinary(img.astype(float), bool(negate), 0.65, 0.196)
    assert np.array_equal(g.navigable, np.flipud(expected == 0))
    assert g.resolution == 0.5 and g.origin == (-2.0, 3.0) and g.geo_origin == (13.19, -59.64)
    assert np.array_equal(g.scores, g.navigable.astype(float))  # no scores: uniform prior on free cells


def test_nav2_modes_scale_and_raw():
    grey = np.array([[0, 100, 200, 255]], np.uint8)
    scale = nav2_occupancy([grey], negate=False, occupied_thresh=0.65, free_thresh=0.25, mode="scale")
    # p = 1, 0.608, 0.216, 0 -> occupied, rint((0.608-0.25)/0.4*100)=89, free, free
    assert scale.tolist() == [[100, 89, 0, 0]]
    raw = nav2_occupancy(
        [np.array([[0, 50, 100, 101]], np.uint8)],
        negate=False,
        occupied_thresh=0.65,
        free_thresh=0.25,
        mode="raw",
    )
    assert raw.tolist() == [[0, 50, 100, -1]]
    rgba = [np.full((1, 2), 255, np.uint8)] * 3 + [np.array([[255, 0]], np.uint8)]
    assert nav2_occupancy(
        rgba, negate=False, occupied_thresh=0.65, free_thresh=0.25, mode="scale"
    ).tolist() == [[0, -1]]
    # trinary averages alpha (as opacity) in with the colour, as nav2 does
    assert nav2_occupancy(
        rgba, negate=False, occupied_thresh=0.65, free_thresh=0.25, mode="trinary"
    ).tolist() == [[0, -1]]


def test_nav2_scores_expression_and_files(tmp_path):
    img = np.full((4, 5), 254, np.uint8)
    img[0, 0] = 0  # occupied, north-west
    base = {"image": "map.pgm", "resolution": 1.0, "origin": [0, 0, 0]}
    g = load_scoremap(_nav2(tmp_path, {**base, "scores": "gray / 254"}, img))
    assert g.scores[0, 0] == 1.0 and g.scores[3, 0] == 0.0 and not g.navigable[3, 0]
    sc = np.random.default_rng(4).random((4, 5))
    np.save(tmp_path / "maps" / "s.npy", sc)
    g = load_scoremap(_nav2(tmp_path, {**base, "scores": "s.npy"}, name="b.yaml"))
    assert np.array_equal(g.scores[g.navigable], sc[g.navigable])
    rgb = _rgb(4, 5)
    _write_rgb(tmp_path / "maps" / "aerial.png", rgb)
    g = load_scoremap(
        _nav2(tmp_path, {**base, "scores": {"file": "aerial.png", "expression": "g"}}, name="c.yaml")
    )
    assert np.array_equal(g.scores[g.navigable], np.flipud(rgb[:, :, 1]).astype(float)[g.navigable])
    np.save(tmp_path / "maps" / "wrong.npy", np.ones((5, 4)))
    with pytest.raises(
        LoaderError,
        match=r"d\.yaml: scores file .*wrong\.npy has shape \(5, 4\), the map image has shape \(4, 5\)",
    ):
        load_scoremap(_nav2(tmp_path, {**base, "scores": "wrong.npy"}, name="d.yaml"))
    with pytest.raises(
        LoaderError,
        match=r"e\.yaml: scores: band expression 'r': unknown band 'r'; bands of this image: gray, b0",
    ):
        load_scoremap(_nav2(tmp_path, {**base, "scores": "r"}, name="e.yaml"))


@pytest.mark.parametrize(
    "change, pattern",
    [
        ({"image": None}, r"missing required key 'image'"),
        ({"resolution": None}, r"missing required key 'resolution'"),
        ({"resolution": "fine"}, r"resolution must be a number, got 'fine'"),
        ({"resolution": 0}, r"resolution must be > 0, got 0"),
        ({"origin": [0, 0, 0.5]}, r"origin yaw must be 0 \(rotated maps are not supported\), got 0\.5"),
        ({"origin": "0 0 0"}, r"origin must be \[x, y, yaw\], got '0 0 0'"),
        ({"negate": 2}, r"negate must be 0, 1, true or false, got 2"),
        ({"occupied_thresh": 1.5}, r"occupied_thresh must be in \[0\.0, 1\.0\], got 1\.5"),
        ({"free_thresh": 0.9}, r"free_thresh \(0\.9\) must not exceed occupied_thresh \(0\.65\)"),
        ({"mode": "fuzzy"}, r"mode must be one of trinary, scale, raw, got 'fuzzy'"),
        ({"geo_origin": [13.0]}, r"geo_origin must be a list of 2 numbers, got \[13\.0\]"),
        ({"colour": "blue"}, r"unknown key 'colour'; allowed: image, resolution"),
        ({"scores": 3}, r"scores must be a band expression, a file name or a mapping, got 3"),
        ({"scores": {"fil": "x.npy"}}, r"scores: unknown key 'fil'"),
        ({"scores": "gray +"}, r"scores: band expression 'gray \+': syntax error"),
        ({"image": "absent.png"}, r"absent\.png: image file does not exist"),
    ],
)
def test_nav2_yaml_rejections(tmp_path, change, pattern):
    doc = {
        "image": "map.pgm",
        "resolution": 0.1,
        "origin": [0.0, 0.0, 0.0],
        "occupied_thresh": 0.65,
        "free_thresh": 0.25,
    }
    for key, value in change.items():
        if value is None:
            doc.pop(key)
        else:
            doc[key] = value
    path = _nav2(tmp_path, doc, np.full((3, 3), 254, np.uint8))
    with pytest.raises(LoaderError, match=pattern):
        load_scoremap(path)


def test_nav2_yaml_not_a_mapping(tmp_path):
    (tmp_path / "l.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(LoaderError, match=r"l\.yaml: must be a YAML mapping of map_server keys, got list"):
        load_scoremap(tmp_path / "l.yaml")
    (tmp_path / "s.yaml").write_text("image: [unclosed\n")
    with pytest.raises(LoaderError, match=r"s\.yaml: not valid YAML"):
        load_scoremap(tmp_path / "s.yaml")


# --- bathymetry -------------------------------------------------------------------------------------------


def test_bathymetry_rule():
    depth = np.array([[np.nan, -1.0, 0.0, 0.3], [1.0, 2.0, 3.0, 50.0]])
    scores, nav = bathymetry_scores(depth, min_depth=0.5, max_depth=3.0, deep="zero")
    assert nav.tolist() == [
        [False, False, False, False],
        [True, True, True, True],
    ]  # land, no-data, too shallow
    assert np.allclose(scores[1], [1.0, 0.5, 0.0, 0.0])  # shallower higher; deeper than the band: score 0
    _, nav = bathymetry_scores(depth, min_depth=0.5, max_depth=3.0, deep="mask")
    assert nav[1].tolist() == [True, True, True, False]
    scores, nav = bathymetry_scores(depth)  # band = all water, d_hi = deepest
    assert nav[0, 3] and scores[0, 3] == 1.0 and scores[1, 3] == 0.0


def test_bathymetry_files(tmp_path):
    depth = np.array([[0.0, 2.0], [4.0, np.nan]])
    np.save(tmp_path / "d.npy", depth)
    g = load_scoremap(tmp_path / "d.npy", kind="bathymetry", resolution=2.0)
    assert (
        g.navigable.tolist() == [[False, True], [True, False]]
        and g.scores[0, 1] == 1.0
        and g.resolution == 2.0
    )
    np.savez(tmp_path / "b.npz", depth=-depth, resolution=5.0, geo_origin=[13.19, -59.64])
    g = load_scoremap(tmp_path / "b.npz", elevation=True)  # npz with depth and no scores: bathymetry
    assert g.navigable.tolist() == [[False, True], [True, False]] and g.geo_origin == (13.19, -59.64)
    tif = np.array([[3.0, -9999.0], [1.0, 2.0]], np.float32)  # north-up
    assert cv2.imwrite(str(tmp_path / "d.tif"), tif)
    g = load_bathymetry(tmp_path / "d.tif", nodata=-9999.0)
    assert g.navigable.tolist() == [[True, True], [True, False]]
    assert np.allclose(g.scores, [[1.0, 0.5], [0.0, 0.0]])


def test_bathymetry_rejections(tmp_path):
    np.save(tmp_path / "d.npy", np.array([[1.0, np.inf]]))
    with pytest.raises(LoaderError, match=r"d\.npy: depth contains inf at \[row 0, col 1\]"):
        load_scoremap(tmp_path / "d.npy", kind="bathymetry")
    np.save(tmp_path / "ok.npy", np.array([[1.0, 2.0]]))
    with pytest.raises(LoaderError, match=r"ok\.npy: max_depth \(0\.5\) must exceed min_depth \(1\.0\)"):
        load_bathymetry(tmp_path / "ok.npy", min_depth=1.0, max_depth=0.5)
    with pytest.raises(LoaderError, match=r"ok\.npy: deep must be one of zero, mask, got 'drop'"):
        load_bathymetry(tmp_path / "ok.npy", deep="drop")
    with pytest.raises(LoaderError, match=r"ok\.npy: min_depth must be a number, got 'x'"):
        load_bathymetry(tmp_path / "ok.npy", min_depth="x")
    np.save(tmp_path / "land.npy", np.array([[-1.0, 0.0]]))
    with pytest.raises(GridError, match=r"land\.npy: no navigable cell"):
        load_scoremap(tmp_path / "land.npy", kind="bathymetry")
    np.savez(tmp_path / "nodepth.npz", scores=np.ones((1, 1)))
    with pytest.raises(LoaderError, match=r"nodepth\.npz: missing array 'depth'"):
        load_scoremap(tmp_path / "nodepth.npz", kind="bathymetry")
    assert cv2.imwrite(str(tmp_path / "rgb.tif"), np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(LoaderError, match=r"rgb\.tif: a bathymetry TIFF must have one band, got 3"):
        load_scoremap(tmp_path / "rgb.tif", kind="bathymetry")
    with pytest.raises(LoaderError, match=r"option 'expression' does not apply to load_bathymetry"):
        load_scoremap(tmp_path / "ok.npy", kind="bathymetry", expression="r")

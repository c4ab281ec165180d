"""Fuzzing the pure input surfaces: whatever arrives, only the module's documented error type comes out.

Surfaces (and the one error each may raise): the visits wire format, every version (CommsError), and the
authenticated envelope around it (a refusal, never an exception, never a mutation accepted); the /scoremap
message (ScoremapMessageError); planner journals on resume (JournalError, MissionError); θ YAML (ThetaError);
scoremap files: .npy, .npz, PNG, JPEG, TIFF, nav2 YAML, GeoTIFF (GridError: LoaderError, AreaError); fence files:
GeoJSON, KML, .plan (AreaError); mission files: .plan, WPL (MissionFileError). Each surface gets mutations of a
valid file (bytes flipped, dropped, repeated, truncated; JSON/YAML trees with values swapped) and, where the format
has structure worth generating, structured inputs. Bounded and derandomized (``test_fuzz_strategies.fuzz_settings``); a
successful parse must also give a usable result (a grid, a policy, a mission that can decide).

Each find of the first campaigns has its own regression test at the end, on the exact input that found it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
import yaml
from affine import Affine
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from test_fuzz_strategies import fuzz_settings, json_text, mutated_bytes, mutated_tree

from asv_sampling.core import comms
from asv_sampling.core.areas import AreaError, apply_area, load_area
from asv_sampling.core.auth import Receiver, seal
from asv_sampling.core.comms import CommsError, decode_visits, encode_visits
from asv_sampling.core.fields import make_field
from asv_sampling.core.grid import Grid, GridError
from asv_sampling.core.journal import JournalError
from asv_sampling.core.mission import BoatMission, MissionError
from asv_sampling.core.missionfiles import (
    FenceCircle,
    MissionFileError,
    MissionPlan,
    plan_document,
    read_plan,
    read_wpl,
    wpl_text,
)
from asv_sampling.core.policy import ThetaError, default_theta_path, load_theta
from asv_sampling.core.scoremaps import load_scoremap, save_npz

GEO = (59.9, 15.0)  # a geo origin for grids that fences must cut
# Damaged inputs make numpy, rasterio and OpenCV warn on their way to the error this module checks for.
pytestmark = [pytest.mark.filterwarnings("ignore::Warning"), pytest.mark.timeout(300)]


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """One folder for the module: each example overwrites its file (Hypothesis reruns a test many times)."""
    return tmp_path_factory.mktemp("fuzz")


def _write(folder: Path, name: str, data: bytes) -> Path:
    path = folder / name
    path.write_bytes(data)
    return path


# ---------------------------------------------------------------------------------------------------------
# visits wire format
# ---------------------------------------------------------------------------------------------------------

# One valid message per wire version, every field of that version set. A new version is one line here
# (test_every_wire_version_has_a_fuzz_seed fails until it is added).
VISIT_SEEDS: dict[int, dict] = {
    1: dict(sender=1, seq=7, cells=[(3, 4), (3, 5), (4, 5), (4, 6)], position=(4, 6), target=(9, 2)),
    2: dict(sender=2, seq=300, cells=[(1, 1), (2, 1), (2, 2)], position=(2, 2), target=(5, 5), step=129, heading=3,
            decisions=4000, intents=[(2, 3), (3, 3), (3, 4)], down=[0, 3, 4]),
    3: dict(sender=1, seq=12, cells=[(0, 0), (0, 1), (1, 1), (7, 9)], position=(7, 9), target=(2, 8), step=40,
            heading=1, decisions=40, intents=[(7, 10)], down=[2], values=[0.25, None, 0.7421875, 1.5]),
}


def _reencode(msg: comms.VisitMessage) -> bytes:
    return encode_visits(msg.sender, msg.seq, msg.cells, position=msg.position, target=msg.target, step=msg.step,
                         heading=msg.heading, decisions=msg.decisions, intents=msg.intents, down=msg.down,
                         values=msg.values, **({} if msg.value_exponent is None else {"value_exponent": msg.value_exponent}))


def _same_content(a: comms.VisitMessage, b: comms.VisitMessage) -> bool:
    keys = ("sender", "seq", "cells", "position", "target", "step", "heading", "decisions", "intents", "down",
            "values")
    return all(getattr(a, k) == getattr(b, k) for k in keys)


def test_every_wire_version_has_a_fuzz_seed():
    assert sorted(VISIT_SEEDS) == sorted(comms.WIRE_VERSIONS)
    for version, fields in VISIT_SEEDS.items():
        assert decode_visits(encode_visits(**fields)).version == version


def _check_decoder(data: bytes) -> None:
    """decode_visits refuses with CommsError or returns a message that survives a re-encode unchanged."""
    try:
        msg = decode_visits(data)
    except CommsError:
        return
    assert msg.version in comms.WIRE_VERSIONS
    if max(msg.sender, msg.seq, msg.step or 0, msg.decisions or 0) >= 2**63:
        return  # the decoder reads 64-bit varints the encoder refuses to write (noted in the report)
    assert _same_content(decode_visits(_reencode(msg)), msg)


@pytest.mark.parametrize("version", sorted(VISIT_SEEDS))
@fuzz_settings(200)
@given(data=st.data())
def test_visit_decoder_on_mutated_messages(version, data):
    _check_decoder(data.draw(mutated_bytes(encode_visits(**VISIT_SEEDS[version]), max_ops=3)))


@fuzz_settings(200)
@given(first=st.sampled_from(sorted(VISIT_SEEDS)), rest=st.binary(max_size=48))
def test_visit_decoder_on_random_bytes_after_a_known_version(first, rest):
    _check_decoder(bytes([first]) + rest)


cells_st = st.lists(st.tuples(st.integers(0, 300), st.integers(0, 300)), max_size=12)
cell_st = st.none() | st.tuples(st.integers(0, 300), st.integers(0, 300))


@fuzz_settings(150)
@given(sender=st.integers(0, 2**40), seq=st.integers(0, 2**40), cells=cells_st, position=cell_st, target=cell_st,
       step=st.none() | st.integers(0, 2**40), heading=st.none() | st.integers(0, 7),
       decisions=st.none() | st.integers(0, 2**40), intents=cells_st, down=st.lists(st.integers(0, 64), max_size=6))
def test_visit_codec_round_trips_every_valid_message(sender, seq, cells, position, target, step, heading,
                                                       decisions, intents, down):
    data = encode_visits(sender, seq, cells, position=position, target=target, step=step, heading=heading,
                         decisions=decisions, intents=intents, down=down)
    msg = decode_visits(data)
    assert (msg.sender, msg.seq, msg.cells, msg.position, msg.target) == (sender, seq, cells, position, target)
    assert (msg.step, msg.heading, msg.decisions) == (step, heading, decisions)
    assert list(msg.intents) == intents and list(msg.down) == sorted(set(down))


AUTH_KEY = bytes(range(32))


@fuzz_settings(200)
@given(version=st.sampled_from(sorted(VISIT_SEEDS)), data=st.data())
def test_authenticated_envelope_accepts_nothing_but_the_original(version, data):
    sealed = seal(encode_visits(**VISIT_SEEDS[version]), key=AUTH_KEY, key_id=1, sender=2, counter=220_000_000_000)
    junk = data.draw(mutated_bytes(sealed, max_ops=3))
    receiver = Receiver({1: AUTH_KEY}, range(4))
    verdict = receiver.accept(junk)
    assert verdict.ok == (junk == sealed) and sum(receiver.counts.values()) == 1
    if verdict.ok:
        assert decode_visits(verdict.payload).version == version


# ---------------------------------------------------------------------------------------------------------
# /scoremap message (std_msgs/Float64MultiArray built in-process: no graph)
# ---------------------------------------------------------------------------------------------------------

SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1.0, 2.0, 0.5, 1e308, -0.0, 5e-324, 2.0**53]
uint32 = st.one_of(st.integers(0, 12), st.sampled_from([2**31, 2**32 - 1, 2**16 + 1]))


@fuzz_settings(150)
@given(h=st.integers(1, 5), w=st.integers(1, 5), geo=st.booleans(), data=st.data())
def test_scoremap_message_decoder_refuses_with_its_error(h, w, geo, data):
    pytest.importorskip("rclpy")
    from std_msgs.msg import MultiArrayDimension

    from asv_sampling.nodes.conversions import ScoremapMessageError, grid_to_msg, msg_to_grid

    grid = Grid(np.arange(h * w, dtype=float).reshape(h, w) + 0.5, None, 2.0, (1.0, -3.0), GEO if geo else None)
    msg = grid_to_msg(grid, version=4)
    values = np.asarray(msg.data, dtype=np.float64).copy()
    for _ in range(data.draw(st.integers(0, 4), "value edits")):
        values[data.draw(st.integers(0, values.size - 1))] = data.draw(
            st.sampled_from(SPECIAL_FLOATS) | st.floats(allow_nan=True, allow_infinity=True))
    cut = data.draw(st.sampled_from(["keep", "truncate", "extend"]))
    if cut == "truncate":
        values = values[: data.draw(st.integers(0, values.size - 1))]
    elif cut == "extend":
        values = np.concatenate([values, np.zeros(data.draw(st.integers(1, 9)))])
    msg.data = values
    if data.draw(st.booleans(), "edit layout"):
        dims = list(msg.layout.dim)
        k = data.draw(st.integers(0, 2))
        label = data.draw(st.sampled_from(["layer", "rows", "cols", "", "x"]))
        dims[k] = MultiArrayDimension(label=label, size=data.draw(uint32), stride=data.draw(uint32))
        if data.draw(st.booleans()):
            dims = dims[: data.draw(st.integers(0, 2))]
        msg.layout.dim = dims
        msg.layout.data_offset = data.draw(st.sampled_from([8, 8, 0, 7, 9, 2**32 - 1]))
    try:
        got, version = msg_to_grid(msg)
    except ScoremapMessageError:
        return
    assert isinstance(got, Grid) and version >= 0 and np.isfinite(got.scores).all()


# ---------------------------------------------------------------------------------------------------------
# planner journal (what a restarted planner reads back)
# ---------------------------------------------------------------------------------------------------------

JOURNAL_SEED = 5


@pytest.fixture(scope="module")
def journal_case(scratch):
    """A real journal of a few samples, heard cells, values and broadcasts; the grid and policy to resume it."""
    grid = make_field("gauss_a", (12, 12), seed=3)
    policy = load_theta(None)
    m = BoatMission.with_policy(grid, 0, policy, JOURNAL_SEED, comm_period=3)
    header = m.journal_header(JOURNAL_SEED, policy, False, "boat0")
    path = scratch / "seed_journal.jsonl"
    m.open_journal(str(path), header)
    m.hear(decode_visits(encode_visits(1, 0, [(10, 10), (10, 11)])))
    m.start((3, 3), 0.0)
    m.decide()
    for t in range(1, 8):
        m.sample(None, float(t))
        if t % 2:
            m.measure(float(t), 0.25 * t, 1.0)  # "value" records too
        m.broadcast()
        m.decide()
    m.journal.close()
    return grid, policy, header, path.read_bytes()


def _resume(grid: Grid, policy, header: dict, path: Path) -> None:
    m = BoatMission.with_policy(grid, 0, policy, JOURNAL_SEED, comm_period=3)
    try:
        resumed = m.resume_journal(str(path), header)
    except (JournalError, MissionError):
        return
    finally:
        if m.journal is not None:
            m.journal.close()
    if resumed:
        m.decide()  # a mission that resumed can plan on


@fuzz_settings(80)
@given(data=st.data())
def test_journal_resume_on_mutated_bytes(journal_case, scratch, data):
    grid, policy, header, seed = journal_case
    _resume(grid, policy, header, _write(scratch, "j.jsonl", data.draw(mutated_bytes(seed, max_ops=3))))


@fuzz_settings(100)
@given(data=st.data())
def test_journal_resume_on_mutated_records(journal_case, scratch, data):
    grid, policy, header, seed = journal_case
    lines = [json.loads(line) for line in seed.decode().splitlines()]
    k = data.draw(st.integers(0, len(lines) - 1), "record")
    lines[k] = data.draw(mutated_tree(lines[k]))
    text = "".join(json.dumps(rec) + "\n" for rec in lines).encode()
    _resume(grid, policy, header, _write(scratch, "j.jsonl", text))


# ---------------------------------------------------------------------------------------------------------
# θ YAML
# ---------------------------------------------------------------------------------------------------------

THETA_TEXT = default_theta_path().read_bytes()


def _check_theta(path: Path) -> None:
    try:
        policy = load_theta(path)
    except ThetaError:
        return
    assert np.isfinite(policy.theta).all() and policy.theta.size == policy.n_parameters


@fuzz_settings(80)
@given(data=st.data())
def test_theta_file_mutated_bytes(scratch, data):
    _check_theta(_write(scratch, "theta.yaml", data.draw(mutated_bytes(THETA_TEXT, max_ops=3, head=400))))


@fuzz_settings(100)
@given(data=st.data())
def test_theta_file_mutated_fields(scratch, data):
    doc = yaml.safe_load(THETA_TEXT)
    doc["theta"] = doc["theta"][:4]  # short lists keep the tree small; the size check still applies
    doc["training"] = {"seed": 0, "iterations": 3000}
    doc = data.draw(mutated_tree(doc))
    _check_theta(_write(scratch, "theta.yaml", yaml.safe_dump(doc).encode()))


# ---------------------------------------------------------------------------------------------------------
# scoremap files
# ---------------------------------------------------------------------------------------------------------


def _check_scoremap(path: Path, **options) -> None:
    try:
        grid = load_scoremap(path, **options)
    except GridError:
        return
    assert isinstance(grid, Grid) and grid.navigable.any() and np.isfinite(grid.scores).all()


def _npy_bytes() -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.arange(48, dtype=np.float64).reshape(6, 8) / 7.0)
    return buf.getvalue()


def _npz_bytes(folder: Path) -> bytes:
    grid = Grid(np.arange(48, dtype=float).reshape(6, 8), np.arange(48).reshape(6, 8) % 5 != 0, 2.5, (1.0, 2.0), GEO)
    path = folder / "seed.npz"
    save_npz(grid, path)
    return path.read_bytes()


def _image_bytes(ext: str, channels: int) -> bytes:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (10, 12) if channels == 1 else (10, 12, channels), dtype=np.uint8)
    ok, buf = cv2.imencode(ext, img)
    assert ok
    return buf.tobytes()


def _geotiff_bytes(folder: Path) -> bytes:
    data = np.tile(np.linspace(1.0, 5.0, 16), (12, 1)).astype(np.float32)
    data[:, :3] = -1.0
    path = folder / "seed_geo.tif"
    with rasterio.open(path, "w", driver="GTiff", width=16, height=12, count=1, dtype="float32", crs="EPSG:32633",
                       transform=Affine(20.0, 0, 500_000.0, 0, -20.0, 6_640_000.0), nodata=-1.0) as ds:
        ds.write(data[None])
    return path.read_bytes()


def _geotiff(folder: Path, name: str, transform: Affine, crs: str = "EPSG:32633") -> Path:
    path = folder / name
    data = np.tile(np.linspace(1.0, 5.0, 16), (12, 1)).astype(np.float32)
    with rasterio.open(path, "w", driver="GTiff", width=16, height=12, count=1, dtype="float32", crs=crs,
                       transform=transform) as ds:
        ds.write(data[None])
    return path


@fuzz_settings(100)
@given(data=st.data())
def test_npy_scoremap_mutated(scratch, data):
    _check_scoremap(_write(scratch, "map.npy", data.draw(mutated_bytes(_npy_bytes(), head=128))))


@fuzz_settings(60)
@given(data=st.data())
def test_npz_scoremap_mutated(scratch, data):
    _check_scoremap(_write(scratch, "map.npz", data.draw(mutated_bytes(_npz_bytes(scratch)))))


npz_arrays = st.dictionaries(
    st.sampled_from(["scores", "navigable", "resolution", "origin", "geo_origin", "depth", "extra"]),
    hnp.arrays(st.sampled_from([np.float64, np.float32, np.int64, np.uint8, np.bool_, np.complex128, "U3"]),
               hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)),
    max_size=5,
)


@fuzz_settings(100)
@given(arrays=npz_arrays)
def test_npz_scoremap_structured(scratch, arrays):
    path = scratch / "gen.npz"
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    _check_scoremap(path)


@pytest.mark.parametrize("ext,channels", [(".png", 1), (".png", 4), (".jpg", 3), (".tif", 1)])
@fuzz_settings(40)
@given(data=st.data())
def test_image_scoremap_mutated(scratch, ext, channels, data):
    path = _write(scratch, f"map{ext}", data.draw(mutated_bytes(_image_bytes(ext, channels))))
    _check_scoremap(path, **({} if channels == 1 else {"expression": "b0 + b1"}))


@fuzz_settings(80)
@given(data=st.data())
def test_geotiff_scoremap_mutated(scratch, data):
    seed = _geotiff_bytes(scratch)
    _check_scoremap(_write(scratch, "geo.tif", data.draw(mutated_bytes(seed, head=1024))), cell_size=40.0)


geo_numbers = st.one_of(st.sampled_from([1e-12, 1e-3, 0.5, 20.0, 1e6, 1e12, -20.0, 0.0]),
                        st.floats(-1e16, 1e16, allow_nan=False), st.just(math.nan), st.just(math.inf))


@fuzz_settings(60)
@given(crs=st.sampled_from(["EPSG:32633", "EPSG:4326", "EPSG:3857", "EPSG:32760"]), a=geo_numbers, e=geo_numbers,
       x0=geo_numbers, y0=geo_numbers, cell=st.sampled_from([None, 40.0, 1e-3, 1e5]))
def test_geotiff_scoremap_structured_geotransforms(scratch, crs, a, e, x0, y0, cell):
    try:
        path = _geotiff(scratch, "gen.tif", Affine(a, 0.0, x0, 0.0, e, y0), crs)
    except (rasterio.errors.RasterioError, ValueError):
        return  # GDAL would not even write it
    _check_scoremap(path, **({} if cell is None else {"cell_size": cell}))


def test_geotiff_bounds_off_the_earth_refused_before_proj(scratch):
    """Bounds no projection puts on the Earth are refused by name before PROJ's bounds transform sees them."""
    path = _geotiff(scratch, "far.tif", Affine(20.0, 0.0, 1e16, 0.0, -20.0, 1e16), "EPSG:32633")
    with pytest.raises(GridError, match="not on the Earth"):
        load_scoremap(path, cell_size=40.0)


NAV2_DOC = {"image": "nav2.png", "resolution": 0.5, "origin": [1.0, 2.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.25, "mode": "trinary", "geo_origin": list(GEO),
            "scores": {"expression": "gray / 255", "clip_negative": True}}


def _nav2_image(folder: Path) -> None:
    img = np.full((8, 10), 254, np.uint8)
    img[:, :2] = 0
    cv2.imwrite(str(folder / "nav2.png"), img)


@fuzz_settings(100)
@given(data=st.data())
def test_nav2_yaml_mutated_fields(scratch, data):
    _nav2_image(scratch)
    doc = data.draw(mutated_tree(NAV2_DOC))
    _check_scoremap(_write(scratch, "map.yaml", yaml.safe_dump(doc).encode()))


@fuzz_settings(60)
@given(data=st.data())
def test_nav2_yaml_mutated_bytes(scratch, data):
    _nav2_image(scratch)
    seed = yaml.safe_dump(NAV2_DOC).encode()
    _check_scoremap(_write(scratch, "map.yaml", data.draw(mutated_bytes(seed))))


# ---------------------------------------------------------------------------------------------------------
# fence files (GeoJSON, KML, QGC .plan geofence)
# ---------------------------------------------------------------------------------------------------------

RING = [[15.0, 59.9], [15.004, 59.9], [15.004, 59.902], [15.0, 59.902]]
FENCE_GEOJSON = {"type": "FeatureCollection", "features": [
    {"type": "Feature", "properties": {"role": "fence"},
     "geometry": {"type": "Polygon", "coordinates": [RING + [RING[0]]]}},
    {"type": "Feature", "properties": {"inclusion": False},
     "geometry": {"type": "MultiPolygon", "coordinates": [[[[15.001, 59.9005], [15.002, 59.9005], [15.002, 59.901],
                                                            [15.001, 59.9005]]]]}},
]}
FENCE_KML = (
    '<?xml version="1.0"?><kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
    "<Placemark><name>fence</name><Polygon><outerBoundaryIs><LinearRing><coordinates>"
    + " ".join(f"{lon},{lat},0" for lon, lat in RING + [RING[0]])
    + "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>"
    "<Placemark><name>keep_out pier</name><Polygon><outerBoundaryIs><LinearRing><coordinates>"
    "15.001,59.9005 15.002,59.9005 15.002,59.901 15.001,59.9005"
    "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark></Document></kml>"
).encode()
PLAN = MissionPlan(
    waypoints=[(59.9001, 15.0005), (59.9012, 15.0021)], home=(59.9, 15.0),
    fence=[[(lat, lon) for lon, lat in RING]], keep_out=[[(59.9005, 15.001), (59.9005, 15.002), (59.901, 15.002)]],
    circles=[FenceCircle(59.901, 15.003, 30.0, False)], cruise_speed=1.5,
)
PLAN_DOC = plan_document(PLAN)


@pytest.fixture(scope="module")
def geo_grid() -> Grid:
    return Grid(np.ones((12, 14)), None, 20.0, (-40.0, -40.0), GEO)


def _check_area(path: Path, grid: Grid) -> None:
    try:
        area = load_area(fence=path)
        cut = apply_area(grid, area)
    except AreaError:
        return
    assert cut.navigable.any()


@fuzz_settings(120)
@given(data=st.data())
def test_geojson_fence_mutated_tree(scratch, geo_grid, data):
    _check_area(_write(scratch, "fence.geojson", json_text(data.draw(mutated_tree(FENCE_GEOJSON)))), geo_grid)


@fuzz_settings(60)
@given(data=st.data())
def test_geojson_fence_mutated_bytes(scratch, geo_grid, data):
    _check_area(_write(scratch, "fence.geojson", data.draw(mutated_bytes(json_text(FENCE_GEOJSON)))), geo_grid)


@fuzz_settings(80)
@given(data=st.data())
def test_kml_fence_mutated_bytes(scratch, geo_grid, data):
    _check_area(_write(scratch, "fence.kml", data.draw(mutated_bytes(FENCE_KML, head=2048))), geo_grid)


@fuzz_settings(100)
@given(data=st.data())
def test_plan_fence_mutated_tree(scratch, geo_grid, data):
    _check_area(_write(scratch, "fence.plan", json_text(data.draw(mutated_tree(PLAN_DOC)))), geo_grid)


# ---------------------------------------------------------------------------------------------------------
# mission files (.plan, WPL 110)
# ---------------------------------------------------------------------------------------------------------


def _check_plan(path: Path) -> None:
    try:
        plan = read_plan(path)
    except MissionFileError:
        return
    assert all(-90 <= lat <= 90 and -180 <= lon <= 180 for lat, lon in plan.waypoints)


@fuzz_settings(120)
@given(data=st.data())
def test_plan_mission_mutated_tree(scratch, data):
    _check_plan(_write(scratch, "m.plan", json_text(data.draw(mutated_tree(PLAN_DOC)))))


@fuzz_settings(80)
@given(data=st.data())
def test_plan_mission_mutated_bytes(scratch, data):
    _check_plan(_write(scratch, "m.plan", data.draw(mutated_bytes(json_text(PLAN_DOC), head=4096))))


WPL = wpl_text(PLAN.waypoints, PLAN.home).encode()
wpl_tokens = st.one_of(st.sampled_from(["nan", "inf", "-1", "1e400", "0x10", "", "16", "٣", "1_0", "9" * 5000]),
                       st.text(max_size=6))


@fuzz_settings(100)
@given(data=st.data())
def test_wpl_mission_mutated(scratch, data):
    if data.draw(st.booleans(), "field edit"):
        lines = WPL.decode().splitlines()
        n = data.draw(st.integers(0, len(lines) - 1))
        cols = lines[n].split("\t")
        cols[data.draw(st.integers(0, len(cols) - 1))] = data.draw(wpl_tokens)
        lines[n] = "\t".join(cols)
        text = ("\n".join(lines) + "\n").encode()
    else:
        text = data.draw(mutated_bytes(WPL))
    path = _write(scratch, "m.waypoints", text)
    try:
        home, waypoints = read_wpl(path)
    except MissionFileError:
        return
    assert all(math.isfinite(lat) and math.isfinite(lon) for lat, lon in waypoints)


# ---------------------------------------------------------------------------------------------------------
# regressions: the inputs the campaigns found, each now a clear error naming file, field and value
# ---------------------------------------------------------------------------------------------------------


def test_theta_file_that_is_not_utf8_is_a_theta_error(scratch):
    # found by test_theta_file_mutated_bytes: the first byte flipped to 0x80 raised UnicodeDecodeError
    path = _write(scratch, "bad_theta.yaml", b"\x80" + THETA_TEXT[1:])
    with pytest.raises(ThetaError, match=r"bad_theta.yaml: not UTF-8 text \(byte 0"):
        load_theta(path)


def test_theta_numbers_past_float64_or_the_digit_limit_are_theta_errors(scratch):
    doc = yaml.safe_load(THETA_TEXT)
    doc["theta"][3] = 10**400
    with pytest.raises(ThetaError, match=r"field 'theta' has a value at index 3 beyond float64"):
        load_theta(_write(scratch, "huge_theta.yaml", yaml.safe_dump(doc).encode()))
    digits = THETA_TEXT.replace(b"format_version: 1", b"format_version: " + b"9" * 5000)
    with pytest.raises(ThetaError, match=r"not usable YAML: Exceeds the limit \(4300 digits\)"):
        load_theta(_write(scratch, "digits_theta.yaml", digits))


@pytest.mark.parametrize("edit,why", [  # both found by test_npy_scoremap_mutated: numpy's header parser leaked them
    (lambda b: b.replace(b"(6, 8)", b"(6, 8 "), "TokenError: \\('EOF in multi-line statement'"),
    (lambda b: b"", "EOFError: No data left in file"),
])
def test_npy_with_a_damaged_header_is_a_loader_error(scratch, edit, why):
    path = _write(scratch, "bad.npy", edit(_npy_bytes()))
    with pytest.raises(GridError, match=rf"bad.npy: (cannot be read as .npy|not a plain numeric .npy).*({why})"):
        load_scoremap(path)


@pytest.mark.parametrize("field,value,message", [
    ("polygons", None, r"field geoFence.polygons must be list, got None"),  # found: TypeError in read_plan
    ("circles", {"a": 1}, r"field geoFence.circles must be list, got \{'a': 1\}"),
])
def test_plan_geofence_that_is_not_a_list_is_a_mission_file_error(scratch, field, value, message):
    doc = json.loads(json.dumps(PLAN_DOC))
    doc["geoFence"][field] = value
    path = _write(scratch, "bad.plan", json_text(doc))
    with pytest.raises(MissionFileError, match=rf"bad.plan: {message}"):
        read_plan(path)
    with pytest.raises(AreaError, match=rf"bad.plan: {message}"):  # the same file as a fence
        load_area(fence=path)


def test_plan_numbers_past_float64_or_the_digit_limit_are_mission_file_errors(scratch):
    doc = json.loads(json.dumps(PLAN_DOC))
    doc["mission"]["items"][0]["params"][4] = 10**400
    with pytest.raises(MissionFileError, match=r"mission.items\[0\].params\[4:6\] must be finite numbers"):
        read_plan(_write(scratch, "huge.plan", json_text(doc)))
    doc = json.loads(json.dumps(PLAN_DOC))
    doc["geoFence"]["circles"][0]["circle"]["radius"] = -(10**400)
    with pytest.raises(MissionFileError, match=r"circle.radius must be > 0 metres, got -1000"):
        read_plan(_write(scratch, "huge.plan", json_text(doc)))
    text = json_text(PLAN_DOC).replace(b'"version": 1}', b'"version": ' + b"7" * 5000 + b"}")
    with pytest.raises(MissionFileError, match=r"not valid JSON \(Exceeds the limit \(4300 digits\)"):
        read_plan(_write(scratch, "digits.plan", text))


def test_geojson_shapes_the_reader_walked_into_are_area_errors(scratch):
    multi = {"type": "MultiPolygon", "coordinates": 5}
    with pytest.raises(AreaError, match=r"geometry.coordinates must be a list, got '5'"):
        load_area(fence=_write(scratch, "f.geojson", json_text(multi)))
    nested: dict = {"type": "Polygon", "coordinates": [RING + [RING[0]]]}
    for _ in range(12):
        nested = {"type": "GeometryCollection", "geometries": [nested]}
    with pytest.raises(AreaError, match=r"nests GeometryCollections deeper than 8"):
        load_area(fence=_write(scratch, "f.geojson", json_text(nested)))
    with pytest.raises(AreaError, match=r"f.geojson: not valid JSON \(maximum recursion depth"):
        load_area(fence=_write(scratch, "f.geojson", b"[" * 100_000))
    ring = [[10**400, 59.9]] + RING[1:] + [RING[0]]
    with pytest.raises(AreaError, match=r"coordinates\[0\]\[0\] must be \[lon, lat\] numbers"):
        load_area(fence=_write(scratch, "f.geojson", json_text({"type": "Polygon", "coordinates": [ring]})))


def test_nav2_numbers_past_float64_or_the_digit_limit_are_loader_errors(scratch):
    _nav2_image(scratch)
    with pytest.raises(GridError, match=r"map.yaml: resolution must be finite, got 1000"):
        load_scoremap(_write(scratch, "map.yaml", yaml.safe_dump({**NAV2_DOC, "resolution": 10**400}).encode()))
    with pytest.raises(GridError, match=r"map.yaml: not valid YAML \(Exceeds the limit"):
        load_scoremap(_write(scratch, "map.yaml", b"resolution: " + b"1" * 5000 + b"\n"))


def test_complex_depths_are_refused_not_cast(scratch):
    # found by test_npz_scoremap_structured: numpy's ComplexWarning, the imaginary part silently dropped
    path = scratch / "depth.npz"
    np.savez(path, depth=np.full((3, 4), 2.0 + 1.0j))
    with pytest.raises(GridError, match=r"depth.npz: depth must be real numbers, got dtype complex128"):
        load_scoremap(path)


@pytest.mark.parametrize("record,message", [
    ({"kind": "value", "index": 99, "value": 1.0}, r"index 99 names no sample"),  # was IndexError
    ({"kind": "value", "index": -1, "value": 1.0}, r"index -1 names no sample"),  # silently rewrote the last one
    ('{"kind":"sample","cell":[3,3],"t":9.0,"mission_time":9.0,"decisions":1e400,"heading":0,"rng":null}',
     r"decisions must be an integer"),  # was OverflowError (1e400 reads as inf)
    ({"kind": "heard", "sender": 1, "seq": 2, "cells": [[1.5, 2]]}, r"cell row must be an integer"),  # was cell 1
    ({"kind": "sample", "cell": [3, 3], "t": 9.0, "mission_time": 9.0, "decisions": 9, "heading": 99, "rng": None},
     r"heading 99 is not in 0..7"),
])
def test_journal_records_that_cannot_be_resumed_are_journal_errors(journal_case, scratch, record, message):
    grid, policy, header, seed = journal_case
    line = record if isinstance(record, str) else json.dumps(record)
    path = _write(scratch, "bad_journal.jsonl", seed + line.encode() + b"\n")
    m = BoatMission.with_policy(grid, 0, policy, JOURNAL_SEED, comm_period=3)
    with pytest.raises(JournalError, match=rf"bad_journal.jsonl: line \d+ \(\w+\) is malformed: .*{message}"):
        m.resume_journal(str(path), header)


def test_journal_whose_last_rng_state_is_damaged_is_a_journal_error(journal_case, scratch):
    grid, policy, header, seed = journal_case
    lines = seed.decode().splitlines()
    last = max(i for i, line in enumerate(lines) if '"kind":"sample"' in line)
    rec = json.loads(lines[last])
    rec["rng"]["state"]["state"] = "not a number"
    lines[last] = json.dumps(rec)
    path = _write(scratch, "bad_rng.jsonl", ("\n".join(lines) + "\n").encode())
    m = BoatMission.with_policy(grid, 0, policy, JOURNAL_SEED, comm_period=3)
    with pytest.raises(JournalError, match=r"bad_rng.jsonl: the last sample's rng state is malformed"):
        m.resume_journal(str(path), header)


@pytest.mark.parametrize("transform,message", [
    # 1e-12 m pixels: GDAL cannot invert the geotransform (rasterio's CPLE_AppDefinedError escaped load_scoremap)
    (Affine(1e-12, 0, 500_000.0, 0, -1e-12, 6_640_000.0), r"CPLE_AppDefinedError: Cannot invert geotransform"),
])
def test_geotiff_that_gdal_cannot_warp_is_a_loader_error(scratch, transform, message):
    path = _geotiff(scratch, "gdal.tif", transform)
    with pytest.raises(GridError, match=rf"gdal.tif: cannot be read by GDAL \({message}"):
        load_scoremap(path, cell_size=40.0)


@pytest.mark.parametrize("transform,crs", [
    (Affine(20.0, 0, 500_000.0, 0, -20.0, 6_640_000.0), "EPSG:4326"),  # UTM metres labelled as degrees
    (Affine(20.0, 0, float("nan"), 0, -20.0, 6_640_000.0), "EPSG:32633"),  # a NaN geotransform
    # 1e12 m pixels: was GDAL's CPLE_AppDefinedError "Too many points" from the footprint transform
    (Affine(1e12, 0, 500_000.0, 0, -1e12, 6_640_000.0), "EPSG:32633"),
])
def test_geotiff_whose_footprint_is_off_the_earth_is_a_loader_error(scratch, transform, crs):
    # was geodesy's GeodesyError from the tangent plane at a centre of (inf, nan) or (6640000, 500000)
    path = _geotiff(scratch, "offearth.tif", transform, crs)
    with pytest.raises(GridError, match=r"offearth.tif: its footprint is not on the Earth .* is the CRS right"):
        load_scoremap(path, cell_size=40.0)

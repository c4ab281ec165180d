"""Grid <-> ROS message conversions, validated, in one place (the wire contract of docs/ARCHITECTURE.md).

Why a Float64MultiArray and not an OccupancyGrid for planning: OccupancyGrid quantises to int8 0..100, and the
planners must see the prior at full float64 precision. The OccupancyGrid here is for RViz only.

``/scoremap`` layout: ``dim = [("layer", 2, 2*H*W), ("rows", H, H*W), ("cols", W, W)]``, ``data_offset = 8``,
``data[0:8] = [format_version=1, resolution, origin_x, origin_y, has_geo (0/1), lat, lon, version]``, then
layer 0 = scores row-major, layer 1 = navigable (1.0 / 0.0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, UInt8MultiArray

from asv_sampling.core.grid import Cell, Grid, GridError

FORMAT_VERSION = 1
HEADER_LEN = 8
FRAME_ID = "map"


class ScoremapMessageError(GridError):
    """A /scoremap message does not follow the encoding; the message says which field and value."""


# --- /scoremap ---------------------------------------------------------------------------------------------
def grid_to_msg(grid: Grid, version: int = 0) -> Float64MultiArray:
    """Encode a Grid exactly (float64 scores, 0/1 navigability, geometry, geodetic origin)."""
    h, w = grid.shape
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label="layer", size=2, stride=2 * h * w),
        MultiArrayDimension(label="rows", size=h, stride=h * w),
        MultiArrayDimension(label="cols", size=w, stride=w),
    ]
    msg.layout.data_offset = HEADER_LEN
    has_geo = grid.geo_origin is not None
    lat, lon = grid.geo_origin if has_geo else (0.0, 0.0)
    header = np.array(
        [FORMAT_VERSION, grid.resolution, grid.origin[0], grid.origin[1], float(has_geo), lat, lon, float(version)],
        dtype=np.float64,
    )
    data = np.concatenate([header, grid.scores.ravel(), grid.navigable.astype(np.float64).ravel()])
    msg.data = data  # rclpy accepts a float64 ndarray without a per-element copy through Python floats
    return msg


def msg_to_grid(msg: Float64MultiArray, source: str = "/scoremap") -> tuple[Grid, int]:
    """Decode and validate a /scoremap message; returns (grid, version). Raises ScoremapMessageError."""
    dims = list(msg.layout.dim)
    if len(dims) != 3:
        raise ScoremapMessageError(f"{source}: layout.dim must have 3 entries (layer, rows, cols), got {len(dims)}")
    labels = [d.label for d in dims]
    if labels != ["layer", "rows", "cols"]:
        raise ScoremapMessageError(f"{source}: layout.dim labels must be ['layer', 'rows', 'cols'], got {labels}")
    layers, h, w = (int(d.size) for d in dims)
    if layers != 2:
        raise ScoremapMessageError(f"{source}: layout.dim[0] (layer) size must be 2, got {layers}")
    if h <= 0 or w <= 0:
        raise ScoremapMessageError(f"{source}: grid size must be positive, got rows={h} cols={w}")
    strides = [int(d.stride) for d in dims]
    if strides != [2 * h * w, h * w, w]:
        raise ScoremapMessageError(
            f"{source}: layout.dim strides must be {[2 * h * w, h * w, w]} for a {h}x{w} grid, got {strides}"
        )
    if int(msg.layout.data_offset) != HEADER_LEN:
        raise ScoremapMessageError(f"{source}: layout.data_offset must be {HEADER_LEN}, got {msg.layout.data_offset}")
    data = np.asarray(msg.data, dtype=np.float64)
    expected = HEADER_LEN + 2 * h * w
    if data.size != expected:
        raise ScoremapMessageError(
            f"{source}: data has {data.size} values, a {h}x{w} grid needs {expected} (8 header + 2 layers)"
        )
    fmt, res, ox, oy, has_geo, lat, lon, version = (float(v) for v in data[:HEADER_LEN])
    if fmt != FORMAT_VERSION:
        raise ScoremapMessageError(f"{source}: data[0] format_version must be {FORMAT_VERSION}, got {fmt}")
    if has_geo not in (0.0, 1.0):
        raise ScoremapMessageError(f"{source}: data[4] has_geo must be 0 or 1, got {has_geo}")
    if not math.isfinite(version) or version != int(version) or version < 0:
        raise ScoremapMessageError(f"{source}: data[7] version must be a non-negative integer, got {version}")
    scores = data[HEADER_LEN : HEADER_LEN + h * w].reshape(h, w)
    nav = data[HEADER_LEN + h * w :].reshape(h, w)
    bad_nav = ~np.isin(nav, (0.0, 1.0))
    if bad_nav.any():
        r, c = np.argwhere(bad_nav)[0]
        raise ScoremapMessageError(
            f"{source}: navigable layer must hold 0.0/1.0, got {nav[r, c]} at [row {r}, col {c}]"
        )
    try:
        grid = Grid(
            scores,
            nav.astype(bool),
            resolution=res,
            origin=(ox, oy),
            geo_origin=(lat, lon) if has_geo else None,
            source=source,
        )
    except GridError as exc:
        raise ScoremapMessageError(str(exc)) from None
    return grid, int(version)


# --- RViz ----------------------------------------------------------------------------------------------------
def grid_to_occupancy(grid: Grid, stamp: Time | None = None, frame_id: str = FRAME_ID) -> OccupancyGrid:
    """For display only: navigable cells 0..99 scaled by the largest score, non-navigable 100 (as nav2)."""
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    h, w = grid.shape
    msg.info.resolution = float(grid.resolution)
    msg.info.width = w
    msg.info.height = h
    msg.info.origin.position.x = float(grid.origin[0])
    msg.info.origin.position.y = float(grid.origin[1])
    msg.info.origin.orientation.w = 1.0
    top = float(grid.scores.max())
    scaled = np.zeros(grid.shape) if top <= 0 else np.rint(99.0 * grid.scores / top)
    cells = np.where(grid.navigable, scaled, 100).astype(np.int8)
    msg.data = cells.ravel().tolist()
    return msg


# --- poses and paths ------------------------------------------------------------------------------------------
def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation about +z (ENU yaw, counter-clockwise from East)."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def pose_stamped(
    x: float, y: float, stamp: Time | None = None, yaw: float = 0.0, frame_id: str = FRAME_ID
) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.pose.position.x = float(x)
    msg.pose.position.y = float(y)
    qx, qy, qz, qw = yaw_quaternion(yaw)
    msg.pose.orientation.x, msg.pose.orientation.y = qx, qy
    msg.pose.orientation.z, msg.pose.orientation.w = qz, qw
    return msg


def cell_pose(
    grid: Grid, cell: Cell, stamp: Time | None = None, toward_from: Cell | None = None, frame_id: str = FRAME_ID
) -> PoseStamped:
    """PoseStamped at a cell centre; facing away from ``toward_from`` (the previous cell) when given."""
    x, y = grid.cell_center(cell)
    yaw = 0.0
    if toward_from is not None:
        yaw = math.atan2(cell[0] - toward_from[0], cell[1] - toward_from[1])
    return pose_stamped(x, y, stamp, yaw, frame_id)


def pose_xy(msg: PoseStamped) -> tuple[float, float]:
    return (float(msg.pose.position.x), float(msg.pose.position.y))


def pose_cell(grid: Grid, msg: PoseStamped) -> Cell | None:
    """The grid cell a pose lies in, or None outside the grid."""
    x, y = pose_xy(msg)
    if not (math.isfinite(x) and math.isfinite(y)):
        return None
    return grid.cell_at(x, y)


def path_msg(
    grid: Grid, cells: Sequence[Cell], stamps: Sequence[Time] | None = None, frame_id: str = FRAME_ID
) -> Path:
    """nav_msgs/Path through cell centres (each pose stamped with its sample time when given)."""
    msg = Path()
    msg.header.frame_id = frame_id
    if stamps:
        msg.header.stamp = stamps[-1]
    prev: Cell | None = None
    for i, cell in enumerate(cells):
        msg.poses.append(cell_pose(grid, cell, stamps[i] if stamps else None, prev, frame_id))
        prev = cell
    return msg


def extend_path(grid: Grid, msg: Path | None, cells: Sequence[Cell], stamps: Sequence[float]) -> Path:
    """``msg`` grown to the visited ``cells`` (a new Path if it is None or longer): O(new cells), not O(path)."""
    if msg is None or len(msg.poses) > len(cells):
        msg = Path()
        msg.header.frame_id = FRAME_ID
    while len(msg.poses) < len(cells):
        i = len(msg.poses)
        msg.poses.append(cell_pose(grid, cells[i], sec_to_stamp(stamps[i]), cells[i - 1] if i else None))
    if stamps:
        msg.header.stamp = sec_to_stamp(stamps[-1])
    return msg


# --- time and bytes -------------------------------------------------------------------------------------------
def stamp_to_sec(stamp: Time) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def sec_to_stamp(t: float) -> Time:
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nsec)


def bytes_msg(data: bytes) -> UInt8MultiArray:
    """UInt8MultiArray carrying ``data`` (the visit-message codec's bytes)."""
    msg = UInt8MultiArray()
    msg.data = bytes(data)
    return msg


def msg_bytes(msg: UInt8MultiArray) -> bytes:
    return bytes(msg.data)

"""scoremap_publisher: load the prior scoremap (any format the core reads) and publish it latched.

Why latched at full precision: planners that start late must still get the map (TRANSIENT_LOCAL), and the policy
must see exactly the prior the core simulation sees (float64 /scoremap; the OccupancyGrid is for RViz only).
The map is republished when the file changes on disk or a parameter changes; a bad new file or parameter is
refused with its reason and the last good map stays published.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from asv_sampling.core.geodesy import parse_lat_lon, parse_xy
from asv_sampling.core.grid import Grid, GridError
from asv_sampling.core.scoremaps import load_scoremap
from asv_sampling.paths import share_path

from . import topics
from .conversions import grid_to_msg, grid_to_occupancy
from .diagnostics import Diagnostics, Health
from .params import (
    ParamSpec,
    Validator,
    declare_specs,
    node_main,
    non_negative,
    parsed_by,
    positive,
    set_validator,
)

NAME = "scoremap_publisher"


def default_scoremap_path() -> Path:
    """The built-in demo field shipped in config/fields/."""
    return share_path("config", "fields", "demo_bay.npz")


def parse_options(text: str) -> dict[str, Any]:
    """Loader options as a YAML/JSON mapping string, e.g. ``{band_expression: "b1 - b2", nodata: 0}``."""
    text = str(text).strip()
    if not text:
        return {}
    try:
        opts = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"loader_options is not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(opts, dict) or not all(isinstance(k, str) for k in opts):
        raise ValueError(f"loader_options must be a mapping of option names to values, got {text!r}")
    return opts


SPECS = (
    ParamSpec("scoremap_file", "", "scoremap file (.npy/.npz/image/nav2 yaml/bathymetry); '' = built-in demo field"),
    ParamSpec("expression", "", "band expression for image scoremaps, e.g. 'g - r'; '' = the loader's default"),
    ParamSpec(
        "loader_options", "", "options for load_scoremap as a YAML mapping, e.g. '{band_expression: \"b1\"}'",
        parsed_by(parse_options),
    ),
    ParamSpec("resolution", 0.0, "cell size in metres overriding the file's; 0 = keep the file's", non_negative),
    ParamSpec("origin", "", "map-frame 'x, y' of cell (0,0)'s outer corner overriding the file's; '' = keep",
              parsed_by(lambda v: parse_xy(v, "origin"))),
    ParamSpec("geo_origin", "", "'lat, lon' (degrees) of map x=y=0 overriding the file's; '' = keep",
              parsed_by(parse_lat_lon)),
    ParamSpec("frame_id", "map", "frame of the published maps", lambda v: None if str(v) else "must not be empty"),
    ParamSpec("poll_period", 1.0, "seconds between checks of the file's modification time", positive),
)


def load_grid(values: dict[str, Any]) -> Grid:
    """Load the scoremap named by the parameter values and apply the overrides (raises GridError)."""
    path = str(values["scoremap_file"]) or str(default_scoremap_path())
    opts = parse_options(values["loader_options"])
    if str(values["expression"]):
        opts["expression"] = str(values["expression"])
    try:
        grid = load_scoremap(path, **opts)
    except TypeError as exc:  # unknown option names reach the loader as keyword arguments
        raise GridError(f"{path}: loader_options {sorted(opts)} not accepted: {exc}") from None
    except OSError as exc:
        raise GridError(f"{path}: cannot read scoremap: {exc.strerror or exc}") from None
    changes: dict[str, Any] = {}
    if float(values["resolution"]) > 0:
        changes["resolution"] = float(values["resolution"])
    origin = parse_xy(values["origin"], "origin")
    if origin is not None:
        changes["origin"] = origin
    geo = parse_lat_lon(values["geo_origin"])
    if geo is not None:
        changes["geo_origin"] = geo
    if changes:
        grid = replace(grid, **changes)  # re-runs Grid validation
    return grid


class ScoremapPublisher(Node):
    """Publishes /scoremap (exact) and /scoremap/occupancy (RViz), both latched."""

    FILE_PARAMS = ("scoremap_file", "expression", "loader_options", "resolution", "origin", "geo_origin")

    def __init__(self) -> None:
        super().__init__(NAME)
        self._ready = False
        self._trial: Grid | None = None  # the grid a run-time parameter change was validated with
        self.values = declare_specs(self, SPECS, on_change=self._on_param)
        # file-dependent parameters are also checked by a trial load, so a bad value is refused, not applied
        for name in self.FILE_PARAMS:
            set_validator(self, name, self._chain(name))
        self.version = 0
        self.grid = load_grid(self.values)  # bad at start-up: GridError -> exit 2 with the reason
        self._stamp = self._file_stamp()
        self.pub = self.create_publisher(Float64MultiArray, topics.SCOREMAP, topics.latched_qos())
        self.occ_pub = self.create_publisher(OccupancyGrid, topics.SCOREMAP_OCCUPANCY, topics.latched_qos())
        self.publish()
        self.timer = self.create_timer(float(self.values["poll_period"]), self._poll)
        self.refusal = ""  # the last refused reload ('' = none since the last good map)
        self.diagnostics = Diagnostics(self, self._health, hardware_id="fleet")
        self._ready = True

    def _health(self) -> Health:
        """/diagnostics: the published version and its source; WARN while a changed file is refused."""
        h, w = self.grid.shape
        values = {"version": self.version, "source": str(self.grid.source), "cells": f"{h}x{w}",
                  "resolution_m": self.grid.resolution}
        if self.refusal:
            return Health("warn", f"keeping v{self.version}: {self.refusal}", values)
        return Health("ok", f"publishing v{self.version}", values)

    def _chain(self, name: str) -> Validator:
        base = next(s.validator for s in SPECS if s.name == name)

        def check(value: Any) -> str | None:
            reason = base(value) if base is not None else None
            if reason or not self._ready:
                return reason
            try:
                self._trial = load_grid({**self.values, name: value})
            except GridError as exc:
                return f"refused, keeping the current map: {exc}"
            return None

        return check

    def _on_param(self, name: str, value: Any) -> None:
        self.values[name] = value
        if name == "poll_period":
            self.timer.cancel()
            self.timer = self.create_timer(float(value), self._poll)
        elif name in self.FILE_PARAMS:
            self.grid = self._trial if self._trial is not None else load_grid(self.values)
            self._trial = None
            self._stamp = self._file_stamp()
            self.get_logger().info(f"parameter {name} changed: republishing")
            self.publish()
        elif name == "frame_id":
            self.publish()

    def _path(self) -> str:
        return str(self.values["scoremap_file"]) or str(default_scoremap_path())

    def _file_stamp(self) -> tuple[int, int] | None:
        try:
            st = os.stat(self._path())
        except OSError:
            return None
        return (st.st_mtime_ns, st.st_size)

    def _poll(self) -> None:
        stamp = self._file_stamp()
        if stamp == self._stamp:
            return
        self._stamp = stamp
        try:
            grid = load_grid(self.values)
        except GridError as exc:
            self.refusal = f"changed file refused: {exc}"
            self.get_logger().error(f"scoremap file changed but is refused, keeping the last good map: {exc}")
            return
        self.refusal = ""
        self.grid = grid
        self.get_logger().info(f"scoremap file {self._path()} changed: republishing")
        self.publish()

    def publish(self) -> None:
        self.version += 1
        self.pub.publish(grid_to_msg(self.grid, self.version))
        stamp = self.get_clock().now().to_msg()
        self.occ_pub.publish(grid_to_occupancy(self.grid, stamp, str(self.values["frame_id"])))
        h, w = self.grid.shape
        self.get_logger().info(
            f"published scoremap v{self.version}: {h}x{w} cells of {self.grid.resolution} m from {self.grid.source}"
        )


def main(argv: list[str] | None = None) -> int:
    return node_main(argv, NAME, __doc__.strip().splitlines()[0], SPECS, ScoremapPublisher, (GridError,))


if __name__ == "__main__":
    raise SystemExit(main())

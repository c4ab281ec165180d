"""End to end: a 3-boat fleet_mission through MAVLink (planner -> bridge -> MAVLink -> simulator -> pose) completes
with a report comparable to the same mission on kinematic_sim."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HORIZON = 12


def free_base_port(step: int = 10, boats: int = 3) -> int:
    """A base port P with P, P+10, P+20 free right now (the simulators bind them moments later)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            base = s.getsockname()[1]
        if base + step * boats >= 65535:
            continue
        socks = []
        try:
            for i in range(boats):
                t = socket.socket()
                socks.append(t)
                t.bind(("127.0.0.1", base + step * i))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free port range")


def seeded_theta(path: Path) -> Path:
    """A fixed, seeded policy: the comparison is about the boat chain, not about a trained theta."""
    from asv_sampling.core.policy import Policy, save_theta

    p = Policy()
    p.theta[:] = np.random.default_rng(0).normal(0.0, 0.1, p.theta.size)
    save_theta(p, path, {"note": "test_mavlink_fleet seeded theta"})
    return path


def run_mission(tmp_path: Path, env: dict, autopilot: str, base_port: int, theta: Path) -> dict:
    cfg = tmp_path / f"fleet_{autopilot}.yaml"
    cfg.write_text(
        "field: fields/demo_bay.npz\n"
        f"theta: {theta}\n"
        f"horizon: {HORIZON}\n"
        "n_boats: 3\n"
        "seed: 3\n"
        "start: corners\n"
        "time_limit: 150\n"
        f"mavlink: {{base_port: {base_port}, port_step: 10}}\n"
    )
    out = tmp_path / f"out_{autopilot}"
    proc = subprocess.run(
        [sys.executable, "-m", "asv_sampling.cli.fleet_mission", "--config", str(cfg), "--autopilot", autopilot,
         "--no-bag", "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=200,
    )
    assert proc.returncode == 0, f"{autopilot}: rc {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
    return json.loads((out / "report.json").read_text())


@pytest.mark.timeout(420)
def test_three_boat_mission_over_mavlink_matches_kinematic(tmp_path, ros_env) -> None:
    base = free_base_port()
    theta = seeded_theta(tmp_path / "theta.yaml")
    kin = run_mission(tmp_path, ros_env, "sim", base, theta)
    mav = run_mission(tmp_path, ros_env, "mavlink-sim", base, theta)
    for rep in (kin, mav):
        assert rep["complete"] is True
        assert len(rep["boats"]) == 3
        for b in rep["boats"]:
            v = np.asarray(b["visited"])
            assert len(v) == HORIZON + 1, (b["name"], len(v))
            steps = np.abs(np.diff(v, axis=0)).max(axis=1)
            assert (steps <= 1).all()  # one cell per step: the boats really drove cell to cell
    # Same starts, same seeds: the MAVLink chain should sample about as well as the kinematic boats.
    assert [b["visited"][0] for b in kin["boats"]] == [b["visited"][0] for b in mav["boats"]]
    rk, rm = kin["team"]["discounted_reward"], mav["team"]["discounted_reward"]
    assert rm == pytest.approx(rk, rel=0.25), (rk, rm)

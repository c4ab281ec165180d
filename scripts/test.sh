#!/usr/bin/env bash
# Sets up .venv and runs every check CI runs: ruff, the pytest suite, and a colcon build whose
# installed executable answers --help (what `ros2 run asv_sampling <exe>` runs on a Jazzy install).
# Usage: bash scripts/test.sh [extra pytest args]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup_venv.sh
export HOME="${HOME:-/tmp}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/.venv/ros_log}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg

echo "== ruff"
.venv/bin/ruff check .

echo "== colcon build (scratch workspace)"
bash scripts/colcon_check.sh

echo "== pytest"
# pytest exits 5 when it collected nothing: that is a failure here like any non-zero code.
.venv/bin/python -m pytest -q -p no:cacheprovider "$@"

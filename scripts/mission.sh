#!/usr/bin/env bash
# Sets up .venv and runs the main job: a 3-boat fleet mission on the built-in field, writing
# report.json, paths.png, rewards.png and a rosbag2 bag to out/mission-<date-time>/ (or the --out you pass).
# Usage: bash scripts/mission.sh [fleet_mission options]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup_venv.sh
export HOME="${HOME:-/tmp}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/out/ros_log}"
export MPLBACKEND=Agg
case " $* " in *" --out "*) exec .venv/bin/fleet_mission "$@" ;; esac
exec .venv/bin/fleet_mission --out "out/mission-$(date +%Y%m%d-%H%M%S)" "$@"

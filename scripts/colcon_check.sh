#!/usr/bin/env bash
# Builds the package with colcon (from the venv, never Debian's) in a scratch workspace and runs one
# installed executable from install/asv_sampling/lib/asv_sampling/ with --help.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ws="$(mktemp -d)"
trap 'rm -rf "$ws"' EXIT
mkdir -p "$ws/src/asv_sampling"
(cd "$root" && git ls-files -z --cached --others --exclude-standard | xargs -0 cp --parents -t "$ws/src/asv_sampling")
cd "$ws"
PATH="$root/.venv/bin:$PATH" "$root/.venv/bin/colcon" build --base-paths src >"$ws/colcon.log" 2>&1 || { cat "$ws/colcon.log"; exit 1; }
exe="$ws/install/asv_sampling/lib/asv_sampling/planner"
[ -x "$exe" ] || { echo "colcon did not install $exe"; ls -R "$ws/install/asv_sampling/lib" || true; exit 1; }
for f in package.xml config/theta_default.yaml; do
  [ -e "$ws/install/asv_sampling/share/asv_sampling/$f" ] || { echo "colcon install lacks share/asv_sampling/$f"; exit 1; }
done
# What `ros2 run asv_sampling planner --help` executes on a real Jazzy install (overlay sourced):
set +u
# shellcheck disable=SC1091
. "$ws/install/setup.bash"
set -u
"$exe" --help >/dev/null
echo "colcon build ok; $(ls "$ws/install/asv_sampling/lib/asv_sampling" | wc -l) executables in lib/asv_sampling"

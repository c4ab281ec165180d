#!/usr/bin/env bash
# Creates .venv in the checkout from the pinned requirements, installs asv_sampling into it (editable) and fills
# numba's on-disk cache with the planners' kernels. Each step runs only when what it depends on changed, so a
# second run on an up-to-date venv is quiet and takes about a second:
#   requirements  <- requirements.txt (its sha256 in .venv/.requirements.sha)
#   the package   <- setup.py, setup.cfg (entry points, data files), the package layout (every __init__.py), this
#                    checkout's path and the venv's Python (.venv/.package.sha), or a missing .venv/bin/fleet_mission
#   numba's cache <- python -m asv_sampling.cli.warm_cache (its own stamp: asv_sampling/core/kernel_cache.py)
# pip's and setuptools' output goes to .venv/setup.log and is shown only when a step fails.
# Usage: bash scripts/setup_venv.sh
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "setup_venv: creating .venv ($("$py" --version 2>&1))"
  "$py" -m venv .venv
fi
log=.venv/setup.log
quietly() {  # "$@" with its output in $log; on failure the log's tail, and stop
  if ! "$@" >"$log" 2>&1; then
    echo "setup_venv: failed: $* (full output: $log)" >&2
    tail -n 40 "$log" >&2
    exit 1
  fi
}
pip=(.venv/bin/python -m pip install --disable-pip-version-check --no-input)

req_stamp=.venv/.requirements.sha
req_want="$(sha256sum requirements.txt | cut -d' ' -f1)"
if [ "$(cat "$req_stamp" 2>/dev/null)" != "$req_want" ]; then
  echo "setup_venv: installing the pinned requirements.txt into .venv (minutes the first time)"
  quietly "${pip[@]}" --upgrade pip
  quietly "${pip[@]}" -r requirements.txt
  echo "$req_want" > "$req_stamp"
  rm -f .venv/.package.sha  # new setuptools or Python packages: install the package again too
fi

pkg_stamp=.venv/.package.sha
pkg_want="$( { echo "$root"; .venv/bin/python -VV; cat setup.py setup.cfg; \
               find asv_sampling -name __init__.py | LC_ALL=C sort; } | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$pkg_stamp" 2>/dev/null)" != "$pkg_want" ] || [ ! -x .venv/bin/fleet_mission ]; then
  echo "setup_venv: installing asv_sampling into .venv (editable: the checkout's sources run as they are)"
  quietly "${pip[@]}" --no-deps -e .
  echo "$pkg_want" > "$pkg_stamp"
fi

.venv/bin/python -m asv_sampling.cli.warm_cache --quiet

"""Where shipped data lives: the ament share dir on an installed package, the source tree otherwise."""

from __future__ import annotations

from pathlib import Path

PACKAGE = "asv_sampling"
_SOURCE_ROOT = Path(__file__).resolve().parent.parent


def share_path(*parts: str) -> Path:
    """Path of a shipped file (e.g. ``share_path('config', 'theta_default.yaml')``).

    Prefers the source tree when it holds the file (editable installs, tests), then the ament index
    (``colcon build`` / ``ros2 run``), so both layouts work without configuration.
    """
    local = _SOURCE_ROOT.joinpath(*parts)
    if local.exists():
        return local
    try:
        from ament_index_python.packages import get_package_share_directory

        shared = Path(get_package_share_directory(PACKAGE)).joinpath(*parts)
        if shared.exists():
            return shared
    except Exception:  # noqa: BLE001 - ament index absent or package not installed: fall through
        pass
    return local

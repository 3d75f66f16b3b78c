"""Where the shipped configuration lives: the install share directory or the source tree."""

from __future__ import annotations

from pathlib import Path

PACKAGE = 'dpf_control'


def config_dir() -> Path:
    """``share/dpf_control/config`` of an install (colcon or pip), else the source tree's."""
    source = Path(__file__).resolve().parents[2] / 'config'
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / 'config'
    except Exception:
        import sys

        return Path(sys.prefix) / 'share' / PACKAGE / 'config'


def config_file(name: str) -> Path:
    """Path of a shipped config file, e.g. ``config_file('sim.yaml')``."""
    return config_dir() / name

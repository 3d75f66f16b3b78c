"""A bag directory: its ``metadata.yaml`` (rosbag2 format version 9) and its ``.mcap`` files.

A bag is a directory ``NAME/`` holding ``metadata.yaml`` and ``NAME.mcap`` (or, split,
``NAME_0.mcap``, ``NAME_1.mcap``, ...). ``metadata.yaml`` lists the files
(``relative_file_paths``), counts the messages per topic and in total, and holds the
recorder's ``custom_data`` (:data:`TIME_SOURCE_KEY` and the wall-time keys). This module finds
the files and reads the metadata; :mod:`dpf_control.bags.writer` writes it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from dpf_control.bags.errors import BagError

__all__ = [
    'MCAP_MAGIC',
    'TIME_SOURCE_KEY',
    'WALL_END_KEY',
    'WALL_START_KEY',
    'dump_yaml',
    'listed_files',
    'load_yaml',
    'mcap_files',
    'mcap_path',
    'read_metadata',
    'split_index',
]

MCAP_MAGIC = b'\x89MCAP0\r\n'
"""The first (and last) bytes of every MCAP file."""

TIME_SOURCE_KEY = 'dpf_control.time_source'
"""``custom_data`` key of ``metadata.yaml``: ``sim`` or ``wall``, the time base of the stamps."""
WALL_START_KEY = 'dpf_control.wall_start_ns'
"""``custom_data`` key: wall time (ns) at which the first message was received."""
WALL_END_KEY = 'dpf_control.wall_end_ns'
"""``custom_data`` key: wall time (ns) at which the last message was received."""

_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def load_yaml(text: str) -> object:
    """``yaml.safe_load`` with libyaml when present (metadata and QoS are read often)."""
    return yaml.load(text, Loader=_YAML_LOADER)


def dump_yaml(data: object) -> str:
    """``yaml.safe_dump`` (key order kept) with libyaml when present."""
    return yaml.dump(data, Dumper=_YAML_DUMPER, sort_keys=False)


def read_metadata(bag_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of ``metadata.yaml``; ``{}`` if absent.

    Raises:
        BagError: The file is unreadable or not rosbag2 metadata.
    """
    file = Path(bag_dir) / 'metadata.yaml'
    try:
        doc = load_yaml(file.read_text(encoding='utf-8'))
    except FileNotFoundError:
        return {}
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as err:
        raise BagError(f'{file} is unreadable: {err}') from err
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{file} is not rosbag2 metadata')
    return info


def listed_files(bag_dir: str | os.PathLike[str]) -> list[Path]:
    """Every file ``metadata.yaml`` lists, whether it exists or not; ``[]`` if it is absent
    or unreadable."""
    path = Path(bag_dir)
    try:
        names = read_metadata(path)['relative_file_paths']
        return [path / str(name) for name in names]
    except (BagError, KeyError, TypeError):
        return []


def split_index(file: Path) -> tuple[int, str]:
    """Sort key of the files of a bag: ``NAME_<i>.mcap`` by ``i``, an unsplit name first."""
    stem, _, index = file.stem.rpartition('_')
    return (int(index), stem) if index.isdigit() else (-1, file.stem)


def mcap_files(bag_dir: str | os.PathLike[str]) -> list[Path]:
    """The ``.mcap`` files of a bag directory in recording order: those ``metadata.yaml``
    lists (when they all exist), else every ``*.mcap`` (split files ``NAME_<i>.mcap`` by ``i``).

    Raises:
        BagError: Not a directory, or no ``.mcap`` file in it.
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory')
    listed = listed_files(path)
    if listed and all(f.is_file() for f in listed):
        return listed
    found = sorted(path.glob('*.mcap'), key=split_index)
    if not found:
        raise BagError(f'{path}: no .mcap file in the directory')
    return found


def mcap_path(bag_dir: str | os.PathLike[str]) -> Path:
    """The ``.mcap`` file of an unsplit bag (``NAME/NAME.mcap``, else the only ``*.mcap``).

    Raises:
        BagError: No single ``.mcap`` file in the directory.
    """
    files = mcap_files(bag_dir)
    if len(files) != 1:
        raise BagError(f'{bag_dir}: expected one .mcap file, found {len(files)}')
    return files[0]

"""What a bag holds, read from the MCAP summary sections: the data of ``dpf_bag info``.

:func:`describe_bag` reads ``metadata.yaml`` (the file list, the recorder's ``custom_data``)
and of every ``.mcap`` file only its footer and summary section (schemas, channels,
statistics, chunk indexes): the time does not grow with the number of messages. A file
without a summary (a recorder killed, a truncated copy) is scanned record by record instead,
leniently up to the first damaged record, and the description says so (``scanned``).
sqlite3 bags are described from ``metadata.yaml`` through rosbags.

Checks: a file ``metadata.yaml`` lists that is missing, an empty or non-MCAP file, and message
counts of ``metadata.yaml`` (in total and per topic) that differ from what the files hold are
found damaged (:attr:`BagDescription.damaged`; ``dpf_bag info`` prints the description and then
fails naming them), as every reader of the bag would fail on them.

Times: the message stamps of a bag recorded by ``dpf_record`` are simulated time when its
``custom_data`` says ``dpf_control.time_source: sim`` (the recorder then also stores the wall
times of the first and last message as ``dpf_control.wall_start_ns``/``wall_end_ns``), wall
time otherwise (a bag from elsewhere: sim time if it ends before 2001, as a simulation
starting at 0 does, else wall time). Frequencies are the topic's message count over the
bag's duration (the summary holds no per-topic time range).
"""

from __future__ import annotations

import contextlib
import datetime
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from dpf_control.bags.bag_qos import qos_from_dicts, qos_to_dict
from dpf_control.bags.errors import BagError, damaged, describe_damage
from dpf_control.bags.metadata import (
    MCAP_MAGIC,
    TIME_SOURCE_KEY,
    WALL_END_KEY,
    WALL_START_KEY,
    listed_files,
    mcap_files,
    read_metadata,
)

__all__ = ['BagDescription', 'FileDescription', 'TopicDescription', 'describe_bag',
           'format_counts', 'format_description']

SIM_BEFORE_NS = 10**18
"""A bag that does not say its time base and ends before this stamp (2001) is in sim time."""


@dataclass(frozen=True)
class TopicDescription:
    """One topic of a bag."""

    name: str
    msgtype: str
    message_count: int
    frequency: float | None
    """Messages per second over the bag's duration (None for a bag of one instant)."""
    qos: tuple[Any, ...]
    """The offered QoS profiles (rosbags ``Qos``)."""
    type_hash: str


@dataclass(frozen=True)
class FileDescription:
    """One storage file of a bag."""

    name: str
    size: int
    message_count: int
    start_ns: int
    end_ns: int
    compression: tuple[str, ...]
    """Chunk compressions found ('' for none)."""
    scanned: bool
    """No summary section: the file was read record by record."""
    note: str = ''
    """What the scan met (a torn or damaged record)."""
    damaged: bool = False
    """The scan stopped at a damaged or torn record, or skipped a damaged chunk; or the file is
    empty, not MCAP, or missing."""
    missing: bool = False
    """Listed in ``metadata.yaml`` but not in the directory."""

    @property
    def problem(self) -> str:
        """What is wrong with the file, one line (``''`` if nothing)."""
        if self.missing:
            return f'{self.name} is missing (listed in metadata.yaml)'
        return f'{self.name}: {self.note}' if self.damaged else ''


@dataclass(frozen=True)
class BagDescription:
    """A bag as ``dpf_bag info`` shows it; times in ns."""

    path: Path
    storage: str
    files: tuple[FileDescription, ...]
    start_ns: int
    end_ns: int
    message_count: int
    topics: dict[str, TopicDescription]
    time_source: str
    """``'sim'`` or ``'wall'``: as the recorder stored it, else :data:`SIM_BEFORE_NS`."""
    custom_data: dict[str, str] = field(default_factory=dict)
    problems: tuple[str, ...] = ()
    """What does not agree between ``metadata.yaml`` and the files (message counts)."""

    @property
    def size(self) -> int:
        """Bytes of all storage files."""
        return sum(f.size for f in self.files)

    @property
    def duration_ns(self) -> int:
        """Time between the first and the last message."""
        return self.end_ns - self.start_ns

    @property
    def scanned(self) -> bool:
        """Some file had no summary and was scanned."""
        return any(f.scanned for f in self.files)

    @property
    def damaged(self) -> list[str]:
        """What was found damaged, one line per file, then what the metadata gets wrong."""
        return [f.problem for f in self.files if f.damaged] + list(self.problems)

    @property
    def compression(self) -> str:
        """Chunk compression of the bag: ``none``, ``zstd``, ``lz4`` or a ``+`` list."""
        found = sorted({c for f in self.files for c in f.compression if c})
        return '+'.join(found) if found else 'none'

    def wall_range(self) -> tuple[int, int] | None:
        """Wall times (ns) of the first and last message, if known."""
        if self.time_source != 'sim':
            return (self.start_ns, self.end_ns) if self.message_count else None
        try:
            return int(self.custom_data[WALL_START_KEY]), int(self.custom_data[WALL_END_KEY])
        except (KeyError, ValueError):
            return None

    def sim_range(self) -> tuple[int, int] | None:
        """Simulated times (ns) of the first and last message, if the stamps are sim time."""
        return (self.start_ns, self.end_ns) if self.time_source == 'sim' else None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        wall, sim = self.wall_range(), self.sim_range()
        return {
            'path': str(self.path), 'storage': self.storage, 'size': self.size,
            'compression': self.compression, 'message_count': self.message_count,
            'start_ns': self.start_ns, 'end_ns': self.end_ns, 'duration_ns': self.duration_ns,
            'time_source': self.time_source,
            'wall': None if wall is None else {'start_ns': wall[0], 'end_ns': wall[1]},
            'sim': None if sim is None else {'start_ns': sim[0], 'end_ns': sim[1]},
            'scanned': self.scanned,
            'files': [{'name': f.name, 'size': f.size, 'message_count': f.message_count,
                       'start_ns': f.start_ns, 'end_ns': f.end_ns,
                       'compression': list(f.compression), 'scanned': f.scanned,
                       'note': f.note, 'damaged': f.damaged, 'missing': f.missing}
                      for f in self.files],
            'problems': self.damaged,
            'topics': [{'name': t.name, 'type': t.msgtype, 'message_count': t.message_count,
                        'frequency': t.frequency, 'type_hash': t.type_hash,
                        'qos': [qos_to_dict(q) for q in t.qos]}
                       for t in self.topics.values()],
            'custom_data': self.custom_data,
        }


class _Channels:
    """Topics met in the files, merged by name."""

    def __init__(self) -> None:
        self.types: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.qos: dict[str, tuple[Any, ...]] = {}
        self.hashes: dict[str, str] = {}

    def add(self, topic: str, msgtype: str, metadata: Mapping[str, str], count: int) -> None:
        self.types.setdefault(topic, msgtype)
        self.counts[topic] = self.counts.get(topic, 0) + count
        if topic not in self.qos:
            try:
                self.qos[topic] = qos_from_dicts(metadata.get('offered_qos_profiles', ''))
            except BagError:
                self.qos[topic] = ()
        self.hashes.setdefault(topic, metadata.get('topic_type_hash', ''))


def _from_summary(file: Path, channels: _Channels) -> FileDescription | None:
    from mcap.reader import make_reader

    with file.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    for cid, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        channels.add(channel.topic, schema.name if schema else '', channel.metadata,
                     stats.channel_message_counts.get(cid, 0))
    compression = tuple(sorted({c.compression for c in summary.chunk_indexes}))
    start, end = ((stats.message_start_time, stats.message_end_time) if stats.message_count
                  else (0, 0))
    return FileDescription(file.name, file.stat().st_size, stats.message_count, start, end,
                           compression, scanned=False)


def _scan(file: Path, channels: _Channels) -> FileDescription:
    """Every record of a file without a summary, up to the first damaged one."""
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    schemas: dict[int, str] = {}
    topics: dict[int, tuple[str, str, Mapping[str, str]]] = {}
    counts: dict[int, int] = {}
    compression: set[str] = set()
    start, end, note = 2**64 - 1, 0, ''
    size = file.stat().st_size

    def take(record: object) -> None:
        nonlocal start, end
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            topics[record.id] = (record.topic, schemas.get(record.schema_id, ''),
                                 record.metadata)
        elif isinstance(record, Message):
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
            start, end = min(start, record.log_time), max(end, record.log_time)

    with file.open('rb') as stream:
        records = StreamReader(stream, emit_chunks=True, record_size_limit=size).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as err:  # a torn or damaged record ends the scan
                note = f'stopped at a damaged or torn record ({describe_damage(err)})'
                break
            if isinstance(record, Chunk):
                compression.add(record.compression)
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as err:  # a damaged chunk: skipped, said in the note
                    note = f'a damaged chunk skipped ({describe_damage(err)})'
                    continue
                for item in inner:
                    take(item)
            else:
                take(record)
    for cid, (topic, msgtype, metadata) in topics.items():
        channels.add(topic, msgtype, metadata, counts.get(cid, 0))
    total = sum(counts.values())
    if not total:
        start = end = 0
    return FileDescription(file.name, size, total, start, end, tuple(sorted(compression)),
                           scanned=True, note=note or 'no summary section', damaged=bool(note))


def describe_bag(bag_dir: str | os.PathLike[str]) -> BagDescription:
    """Describe a bag (see the module docstring).

    Raises:
        BagError: Not a bag directory, or a file that is not MCAP at all.
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory')
    meta = read_metadata(path)
    custom = {str(k): str(v) for k, v in (meta.get('custom_data') or {}).items()}
    source = custom.get(TIME_SOURCE_KEY, 'unknown')
    if meta.get('storage_identifier', 'mcap') != 'mcap':
        return _describe_with_rosbags(path, meta, custom, source)
    channels = _Channels()
    files = []
    listed = listed_files(path)
    for file in listed or mcap_files(path):
        if not file.is_file():
            files.append(FileDescription(file.name, 0, 0, 0, 0, (), scanned=False,
                                         note='missing', damaged=True, missing=True))
            continue
        try:
            with file.open('rb') as stream:
                if stream.read(8) != MCAP_MAGIC:
                    files.append(FileDescription(
                        file.name, file.stat().st_size, 0, 0, 0, (), scanned=False,
                        note='an empty file' if not file.stat().st_size else 'not an MCAP file',
                        damaged=True))
                    continue
            described = _from_summary(file, channels)
        except Exception:  # a damaged summary: scan the file instead
            described = None
        if described is None:
            try:
                described = _scan(file, channels)
            except Exception as err:  # nothing readable at all
                raise damaged(path, err) from err
        files.append(described)
    if not any(f.size and f.note not in ('an empty file', 'not an MCAP file') for f in files):
        unusable = [f.problem for f in files]
        raise BagError(f'{path} is not a bag: {"; ".join(unusable)}')
    for item in meta.get('topics_with_message_count') or []:  # QoS of rosbag2's own bags
        topic = (item or {}).get('topic_metadata') or {}
        name = topic.get('name')
        if name in channels.types and not channels.qos.get(name):
            with contextlib.suppress(BagError):
                channels.qos[name] = qos_from_dicts(topic.get('offered_qos_profiles') or [])
            channels.hashes[name] = channels.hashes.get(name) or topic.get(
                'type_description_hash', '')
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    desc = _build(path, 'mcap', tuple(files), start, end, channels, source, custom)
    return replace(desc, problems=tuple(_count_problems(meta, desc)))


def _count_problems(meta: Mapping[str, Any], desc: BagDescription) -> list[str]:
    """Where the counts of ``metadata.yaml`` differ from what the files hold."""
    total = meta.get('message_count')
    if not isinstance(total, int) or isinstance(total, bool):
        return []
    problems = []
    if total != desc.message_count:
        problems.append(f'metadata.yaml counts {total} messages, the files hold '
                        f'{desc.message_count}')
    for item in meta.get('topics_with_message_count') or []:
        name = ((item or {}).get('topic_metadata') or {}).get('name')
        count = (item or {}).get('message_count')
        held = desc.topics[name].message_count if name in desc.topics else 0
        if isinstance(count, int) and count != held:
            problems.append(f'metadata.yaml counts {count} messages of {name}, the files '
                            f'hold {held}')
    return problems


def _build(path: Path, storage: str, files: tuple[FileDescription, ...], start: int, end: int,
           channels: _Channels, source: str, custom: dict[str, str]) -> BagDescription:
    seconds = (end - start) / 1e9
    topics = {
        name: TopicDescription(name, channels.types[name], channels.counts[name],
                               channels.counts[name] / seconds if seconds > 0 else None,
                               channels.qos.get(name, ()), channels.hashes.get(name, ''))
        for name in sorted(channels.types)}
    if source not in ('sim', 'wall'):
        source = 'sim' if end < SIM_BEFORE_NS else 'wall'
    return BagDescription(path, storage, files, start, end,
                          sum(t.message_count for t in topics.values()), topics, source, custom)


def _describe_with_rosbags(path: Path, meta: dict[str, Any], custom: dict[str, str],
                           source: str) -> BagDescription:
    from dpf_control.bags.reader import bag_info

    info = bag_info(path)
    channels = _Channels()
    for topic in info.topics.values():
        channels.add(topic.name, topic.msgtype, {}, topic.message_count)
        channels.qos[topic.name] = topic.qos
    files = tuple(FileDescription(str(name), (path / str(name)).stat().st_size, 0, 0, 0, (),
                                  scanned=False)
                  for name in meta.get('relative_file_paths') or []
                  if (path / str(name)).is_file())
    return _build(path, str(meta.get('storage_identifier')), files, info.start_ns, info.end_ns,
                  channels, source, custom)


# --- text ------------------------------------------------------------------------------------

def _size(n: int) -> str:
    size = float(n)
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if size < 1024 or unit == 'GiB':
            return f'{size:.0f} {unit}' if unit == 'B' else f'{size:.1f} {unit}'
        size /= 1024
    return str(size)


def _wall(ns: int) -> str:
    stamp = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.UTC)
    return f'{stamp:%Y-%m-%d %H:%M:%S.%f}'[:-3] + ' UTC'


def _qos_text(qos: tuple[Any, ...]) -> str:
    if not qos:
        return '-'
    q = qos[0]
    return (f'{q.reliability.name.lower()}, {q.durability.name.lower()}, '
            f'{q.history.name.lower()} {q.depth}')


def format_description(desc: BagDescription) -> str:
    """The text of ``dpf_bag info``."""
    wall, sim = desc.wall_range(), desc.sim_range()
    lines = [
        f'Bag:           {desc.path}',
        f'Storage:       {desc.storage}, {len(desc.files)} file(s), {_size(desc.size)}',
        f'Compression:   {desc.compression} (MCAP chunks)',
        f'Duration:      {desc.duration_ns / 1e9:.3f} s ({desc.time_source} time stamps)',
        f'Messages:      {desc.message_count}',
        'Start (wall):  ' + (_wall(wall[0]) if wall else '-'),
        'End (wall):    ' + (_wall(wall[1]) if wall else '-'),
        'Start (sim):   ' + (f'{sim[0] / 1e9:.3f} s' if sim else '-'),
        'End (sim):     ' + (f'{sim[1] / 1e9:.3f} s' if sim else '-'),
    ]
    for f in desc.files:
        if f.scanned:
            lines.append(f'Note:          {f.name}: {f.note}; read by a full scan')
        elif f.damaged:
            lines.append(f'Note:          {f.problem}')
    for problem in desc.problems:
        lines.append(f'Note:          {problem}')
    lines.append('Topics:')
    width = max((len(t) for t in desc.topics), default=0)
    twidth = max((len(t.msgtype) for t in desc.topics.values()), default=0)
    for t in desc.topics.values():
        hz = f'{t.frequency:9.2f} Hz' if t.frequency is not None else '        - Hz'
        lines.append(f'  {t.name:<{width}}  {t.msgtype:<{twidth}}  {t.message_count:>9}  '
                     f'{hz}  {_qos_text(t.qos)}')
    return '\n'.join(lines)


def format_counts(counts: Mapping[str, int]) -> list[str]:
    """Lines ``topic: count`` sorted by topic, for summaries printed by the tools."""
    width = max((len(topic) for topic in counts), default=0)
    return [f'{topic:<{width}}  {counts[topic]}' for topic in sorted(counts)]

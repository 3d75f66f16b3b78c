"""Rosbag2 bags with MCAP storage: writing, reading and recovery.

Shared by ``dpf_bag`` (``dpf_record``, ``dpf_replay``), the offline evaluator and the scenario
runner. The module needs no ROS installation: reading is built on ``rosbags`` (its public
readers and the message definitions of the ``ros2_jazzy`` typestore) and ``mcap`` (lenient
streaming read of a truncated file); writing on :mod:`dpf_control.bags.mcap_writer` (the public
MCAP format) and a ``metadata.yaml`` written here (rosbag2 format version 9).

A bag is a directory ``NAME/`` holding ``metadata.yaml`` and ``NAME.mcap`` (or, split,
``NAME_0.mcap``, ``NAME_1.mcap``, ...), readable by ``ros2 bag``, Foxglove, rosbags and
``mcap``/``mcap_ros2``: every channel carries its full message definition (``ros2msg``), its
RIHS01 type hash and its QoS; chunks may be zstd or lz4 compressed and carry a CRC32.

Damage: any failure of a reader on a bag (a truncated or corrupted file, a CRC mismatch, fewer
messages than the metadata counts) is raised as one :class:`BagError` naming the bag
(:func:`damaged`), never as the reader's own exception and never as a silently shorter read.

Crash safety: :class:`BagRecorder` closes an MCAP chunk whenever it holds ``chunk_size``
bytes or ``flush_interval`` seconds have passed since the last flush, and flushes the file
after every chunk. A recorder killed with SIGKILL therefore loses at most the open chunk;
:func:`recover_bag` rebuilds a complete bag (summary, index, ``metadata.yaml``) from the
intact chunks.

Example, a round trip::

    with BagRecorder('out/run1') as rec:
        rec.add_topic('/desired_speed', 'std_msgs/msg/Float64')
        rec.write('/desired_speed', 1_000_000_000, cdr_bytes)
    for topic, msgtype, t_ns, data in read_messages('out/run1'):
        ...
"""

from __future__ import annotations

import functools
import math
import os
import shutil
import time
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, cast

import yaml
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from dpf_control.bags.mcap_writer import COMPRESSIONS, McapError, McapFileWriter

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

__all__ = [
    'DEFAULT_CHUNK_SIZE',
    'DEFAULT_FLUSH_INTERVAL',
    'TIME_SOURCE_KEY',
    'WALL_END_KEY',
    'WALL_START_KEY',
    'BagError',
    'BagInfo',
    'BagMessage',
    'BagReader',
    'BagRecorder',
    'BagSummary',
    'BagTopic',
    'RecoverResult',
    'TypedMessage',
    'bag_info',
    'bag_topics',
    'format_counts',
    'jazzy_typestore',
    'make_qos',
    'mcap_path',
    'read_deserialized',
    'read_messages',
    'recover_bag',
]

DEFAULT_CHUNK_SIZE = 256 * 1024
"""Bytes of messages per MCAP chunk."""

DEFAULT_FLUSH_INTERVAL = 1.0
"""Seconds after which a non-empty chunk is closed and flushed even if not full."""

_MAX_CHUNK_SIZE = 64 * 2**20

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


class BagError(Exception):
    """A bag cannot be written, read or recovered."""


class BagMessage(NamedTuple):
    """One serialized message read from a bag."""

    topic: str
    msgtype: str
    timestamp: int
    """Receive time (ns) recorded with the message."""
    data: bytes
    """CDR bytes exactly as they were recorded."""


class TypedMessage(NamedTuple):
    """One message read from a bag, deserialised into a rosbags message object."""

    topic: str
    msgtype: str
    timestamp: int
    msg: object


class BagTopic(NamedTuple):
    """A topic of a bag."""

    name: str
    msgtype: str
    message_count: int
    qos: tuple[Qos, ...]
    """The QoS profiles stored with the connection (offered_qos_profiles)."""

    @property
    def latched(self) -> bool:
        """Whether the topic was recorded transient-local (a latched topic)."""
        return any(q.durability == QosDurability.TRANSIENT_LOCAL for q in self.qos)


class BagInfo(NamedTuple):
    """What a bag holds; times in ns, ``0`` for an empty bag."""

    path: Path
    start_ns: int
    """Stamp of the first message."""
    end_ns: int
    """Stamp of the last message."""
    message_count: int
    topics: dict[str, BagTopic]

    @property
    def duration_ns(self) -> int:
        """Time between the first and the last message (ns)."""
        return self.end_ns - self.start_ns


class BagSummary(NamedTuple):
    """What :meth:`BagRecorder.close` wrote."""

    path: Path
    message_counts: dict[str, int]
    """Messages written per topic (every added topic, also those with none)."""
    start_ns: int
    end_ns: int

    @property
    def message_count(self) -> int:
        """Messages written in total."""
        return sum(self.message_counts.values())

    @property
    def duration_ns(self) -> int:
        """Time between the first and the last message (ns)."""
        return self.end_ns - self.start_ns


class RecoverResult(NamedTuple):
    """What :func:`recover_bag` did."""

    path: Path
    """The usable bag: the input directory, or the output directory if one was given."""
    rebuilt: bool
    """False when the bag was intact and left alone."""
    message_counts: dict[str, int]
    """Messages in the usable bag per topic."""
    truncated: bool
    """The input ended inside a record (the usual SIGKILL case)."""
    backup: Path | None
    """Where the damaged ``.mcap`` was kept after an in-place rebuild."""
    skipped_chunks: int = 0
    """Damaged chunks (CRC mismatch) left out."""

    @property
    def message_count(self) -> int:
        """Messages in the usable bag in total."""
        return sum(self.message_counts.values())


@functools.cache
def jazzy_typestore() -> Typestore:
    """The rosbags typestore with the message definitions of ROS 2 Jazzy."""
    return get_typestore(Stores.ROS2_JAZZY)


def make_qos(*, reliable: bool = True, transient_local: bool = False, depth: int = 10) -> Qos:
    """A rosbag2 QoS profile (keep-last ``depth``) to store with a connection."""
    zero = QosTime(0, 0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


_QOS_ENUMS = ('history', 'reliability', 'durability', 'liveliness')


def qos_to_dict(qos: Qos) -> dict[str, object]:
    """A QoS profile as rosbag2 (format version 9) stores it in YAML."""
    def dur(t: QosTime) -> dict[str, int]:
        return {'sec': t.sec, 'nsec': t.nsec}

    return {
        'history': qos.history.name.lower(),
        'depth': qos.depth,
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': dur(qos.deadline),
        'lifespan': dur(qos.lifespan),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': dur(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': qos.avoid_ros_namespace_conventions,
    }


def qos_from_dicts(items: object) -> tuple[Qos, ...]:
    """QoS profiles from rosbag2's YAML (a list of dicts, or its text); unknown values kept
    as ``UNKNOWN``.

    Raises:
        BagError: Not a list of QoS mappings.
    """
    if isinstance(items, str):
        try:
            items = load_yaml(items) if items.strip() else []
        except yaml.YAMLError as err:
            raise BagError(f'bad offered_qos_profiles: {err}') from err
    if not isinstance(items, list):
        raise BagError(f'bad offered_qos_profiles: {items!r}')
    out = []
    enums = {'history': QosHistory, 'reliability': QosReliability,
             'durability': QosDurability, 'liveliness': QosLiveliness}
    for item in items:
        if not isinstance(item, dict):
            raise BagError(f'bad QoS profile: {item!r}')
        values: dict[str, object] = {}
        for key, enum in enums.items():
            value = item.get(key, 'unknown')
            try:
                values[key] = enum(value) if isinstance(value, int) else enum[str(value).upper()]
            except (KeyError, ValueError):
                values[key] = enum['UNKNOWN']

        def dur(key: str, item: dict = item) -> QosTime:
            value = item.get(key) or {}
            return QosTime(int(value.get('sec', 0)), int(value.get('nsec', 0)))

        out.append(Qos(
            history=values['history'], depth=int(item.get('depth', 0)),  # type: ignore[arg-type]
            reliability=values['reliability'],  # type: ignore[arg-type]
            durability=values['durability'],  # type: ignore[arg-type]
            deadline=dur('deadline'), lifespan=dur('lifespan'),
            liveliness=values['liveliness'],  # type: ignore[arg-type]
            liveliness_lease_duration=dur('liveliness_lease_duration'),
            avoid_ros_namespace_conventions=bool(item.get('avoid_ros_namespace_conventions')),
        ))
    return tuple(out)


class _Topic(NamedTuple):
    name: str
    msgtype: str
    msgdef: str
    rihs01: str
    qos: tuple[Qos, ...]


class _FileStats(NamedTuple):
    path: str
    start_ns: int
    end_ns: int
    message_count: int


class BagRecorder:
    """Writes serialized messages to a new rosbag2 MCAP bag; usable without ROS.

    Topics are added with :meth:`add_topic` (message definition and hash from the Jazzy
    typestore unless given), messages written with :meth:`write` in any thread-confined way
    (not thread-safe). :meth:`close` writes the summary and ``metadata.yaml``; also a context
    manager, which closes on any exit so that everything written stays readable.

    The MCAP files are written by :class:`~dpf_control.bags.mcap_writer.McapFileWriter`. Without
    splitting the bag holds one file ``NAME.mcap``; with ``max_bag_size`` or
    ``max_bag_duration`` a new file ``NAME_<i>.mcap`` (i = 0, 1, ...) starts before the
    message that would exceed the limit, each a complete MCAP with every topic's schema and
    channel, all listed in the one ``metadata.yaml`` (as rosbag2 splits).

    Args:
        path: The bag directory to create; must not exist.
        chunk_size: Bytes per MCAP chunk, at most 64 MiB.
        flush_interval: Close and flush a non-empty chunk after this many seconds (checked on
            every :meth:`write`; call :meth:`flush` from a timer when messages may stop).
            ``0`` flushes only full chunks.
        typestore: Source of message definitions, default :func:`jazzy_typestore`.
        compression: MCAP chunk compression: ``''`` (none), ``'zstd'`` or ``'lz4'``.
        max_bag_size: Start a new file when the current one holds this many bytes (0: never).
        max_bag_duration: Start a new file when a message is this many seconds after the
            current file's first message (0: never).
        custom_data: Strings stored as ``custom_data`` in ``metadata.yaml`` (updatable until
            :meth:`close` through :attr:`custom_data`).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval: float = DEFAULT_FLUSH_INTERVAL,
        typestore: Typestore | None = None,
        compression: str = '',
        max_bag_size: int = 0,
        max_bag_duration: float = 0.0,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        if not 0 < chunk_size <= _MAX_CHUNK_SIZE:
            raise ValueError(f'chunk_size must be in (0, {_MAX_CHUNK_SIZE}], got {chunk_size}')
        if not flush_interval >= 0.0:
            raise ValueError(f'flush_interval must be >= 0, got {flush_interval}')
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of {COMPRESSIONS[1:]} or empty, '
                             f'got {compression!r}')
        if max_bag_size < 0:
            raise ValueError(f'max_bag_size must be >= 0, got {max_bag_size}')
        if not (max_bag_duration >= 0.0 and math.isfinite(max_bag_duration)):
            raise ValueError(f'max_bag_duration must be >= 0, got {max_bag_duration}')
        self.path = Path(path)
        self.chunk_size = chunk_size
        self.flush_interval = flush_interval
        self.typestore = typestore or jazzy_typestore()
        self.compression = compression
        self.max_bag_size = max_bag_size
        self.max_bag_duration_ns = round(max_bag_duration * 1e9)
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self._split = bool(max_bag_size or self.max_bag_duration_ns)
        self._file_start = 0
        self._file: McapFileWriter | None = None
        self._files: list[_FileStats] = []
        self._topics: dict[str, _Topic] = {}
        self._cids: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._start = 2**63 - 1
        self._end = 0
        self._last_flush = 0.0
        self._opened = False
        self._summary: BagSummary | None = None

    @property
    def is_open(self) -> bool:
        """Whether the bag is open for writing."""
        return self._file is not None

    @property
    def topics(self) -> dict[str, str]:
        """Added topics and their message types."""
        return {name: topic.msgtype for name, topic in self._topics.items()}

    @property
    def files(self) -> list[Path]:
        """The bag's MCAP files so far (the open one last)."""
        names = [Path(f.path) for f in self._files]
        if self._file is not None:
            names.append(self._file.path)
        return [self.path / n.name for n in names]

    def open(self) -> None:
        """Create the bag directory and the first ``.mcap`` file.

        Raises:
            BagError: The path exists or cannot be created.
        """
        if self._opened:
            raise BagError(f'{self.path}: BagRecorder can be opened once')
        if self.path.exists():
            raise BagError(f'{self.path} exists already, not overwriting')
        try:
            self.path.mkdir(parents=True)
        except OSError as err:
            raise BagError(f'cannot create bag {self.path}: {err.strerror or err}') from err
        self._opened = True
        self._open_file()
        self._last_flush = time.monotonic()

    def _open_file(self) -> None:
        name = (f'{self.path.name}_{len(self._files)}.mcap' if self._split
                else f'{self.path.name}.mcap')
        try:
            writer = McapFileWriter(self.path / name, compression=self.compression,
                                    chunk_size=self.chunk_size,
                                    library=f'dpf_control, rosbags {_rosbags_version()}')
        except McapError as err:
            raise BagError(str(err)) from err
        schemas: dict[str, int] = {}
        for topic in self._topics.values():
            self._add_channel(writer, schemas, topic)
        self._file = writer
        self._schemas = schemas

    @staticmethod
    def _add_channel(writer: McapFileWriter, schemas: dict[str, int], topic: _Topic) -> int:
        sid = schemas.get(topic.msgtype)
        if sid is None:
            encoding = 'ros2idl' if topic.msgdef.startswith('=' * 80 + '\nIDL: ') else 'ros2msg'
            sid = schemas[topic.msgtype] = writer.add_schema(
                topic.msgtype, encoding, topic.msgdef.encode())
        qos = dump_yaml([qos_to_dict(q) for q in topic.qos]).strip()
        return writer.add_channel(topic.name, sid, metadata={
            'offered_qos_profiles': qos if topic.qos else '',
            'topic_type_hash': topic.rihs01,
        })

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` was added."""
        return topic in self._topics

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        *,
        qos: Sequence[Qos] = (),
        msgdef: str | None = None,
        rihs01: str | None = None,
    ) -> None:
        """Register ``topic`` of type ``msgtype``; once per topic.

        Args:
            topic: Topic name.
            msgtype: ``package/msg/Name``.
            qos: QoS profiles stored as the connection's offered_qos_profiles.
            msgdef: Full ``ros2msg`` definition; with ``rihs01`` overrides the typestore.
            rihs01: The type hash matching ``msgdef``.

        Raises:
            BagError: Bag not open, topic added before, or type unknown to the typestore.
        """
        writer = self._require_open()
        if topic in self._topics:
            raise BagError(f'topic {topic} was already added')
        if msgdef is None or rihs01 is None:
            if msgtype not in self.typestore.fielddefs:
                raise BagError(f'message type {msgtype!r} of {topic} is not in the typestore')
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            rihs01 = self.typestore.hash_rihs01(msgtype)
        spec = _Topic(topic, msgtype, msgdef, rihs01, tuple(qos))
        self._topics[topic] = spec
        self._counts[topic] = 0
        self._cids[topic] = self._add_channel(writer, self._schemas, spec)

    def write(self, topic: str, timestamp: int, data: bytes | memoryview) -> None:
        """Append one serialized message of an added topic, stamped ``timestamp`` (ns).

        Raises:
            BagError: Bag not open, topic not added, or the write failed.
        """
        self.write_many(((topic, timestamp, data),))

    def write_many(self, messages: Iterable[tuple[str, int, bytes | memoryview]]) -> None:
        """Append serialized messages ``(topic, timestamp, data)`` of added topics, in order.

        Raises:
            BagError: Bag not open, a topic not added (nothing of ``messages`` written), or
                the write failed (a full disk: the bag must then be closed).
        """
        writer = self._file
        if writer is None:
            raise BagError(f'{self.path} is not open')
        cids = self._cids
        try:
            batch = [(cids[topic], t, data) for topic, t, data in messages]
        except KeyError as err:
            raise BagError(f'topic {err.args[0]} was not added') from None
        if not batch:
            return
        try:
            if self._split:
                self._write_split(batch)
            else:
                writer.write_many(batch)
        except McapError as err:
            raise BagError(str(err)) from err
        if self.flush_interval and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def _write_split(self, batch: list[tuple[int, int, bytes | memoryview]]) -> None:
        """Write message by message, starting a new file before one that exceeds a limit."""
        size, duration = self.max_bag_size, self.max_bag_duration_ns
        for message in batch:
            writer = cast('McapFileWriter', self._file)
            if not writer.message_count:
                self._file_start = message[1]
            elif ((size and writer.size + len(message[2]) + 31 > size)
                  or (duration and message[1] - self._file_start >= duration)):
                self._rotate()
                writer = cast('McapFileWriter', self._file)
                self._file_start = message[1]
            writer.write_many((message,))

    def _rotate(self) -> None:
        self._close_file()
        self._open_file()

    def _close_file(self) -> None:
        writer = cast('McapFileWriter', self._file)
        self._file = None
        writer.close_chunk()
        for topic, cid in self._cids.items():
            self._counts[topic] += writer.counts.get(cid, 0)
        count = writer.message_count
        start, end = (writer.start_time, writer.end_time) if count else (0, 0)
        if count:
            self._start, self._end = min(self._start, start), max(self._end, end)
        self._files.append(_FileStats(writer.path.name, start, end, count))
        writer.close({'rosbag2': {'serialized_metadata': dump_yaml(
            {'relative_file_paths': [writer.path.name], 'message_count': count})}})

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and flush it to the file.

        Raises:
            BagError: The write failed.
        """
        writer = self._require_open()
        try:
            writer.close_chunk()
        except McapError as err:
            raise BagError(str(err)) from err
        self._last_flush = time.monotonic()

    def message_counts(self) -> dict[str, int]:
        """Messages written so far per added topic."""
        if self._summary is not None:
            return dict(self._summary.message_counts)
        counts = dict(self._counts)
        if self._file is not None:
            file_counts = self._file.counts
            for topic, cid in self._cids.items():
                counts[topic] += file_counts.get(cid, 0)
        return counts

    def close(self) -> BagSummary:
        """Write the open chunk, the MCAP summary and ``metadata.yaml``; idempotent.

        Raises:
            BagError: The file or ``metadata.yaml`` cannot be written (a full disk); the
                bag is then left for :func:`recover_bag`.
        """
        if self._summary is not None:
            return self._summary
        writer = self._require_open()
        try:
            self._close_file()
        except McapError as err:
            writer.abort()
            raise BagError(f'cannot close bag {self.path}: {err}') from err
        counts = dict(self._counts)
        start, end = (self._start, self._end) if any(counts.values()) else (0, 0)
        try:
            self._write_metadata(counts, start, end)
        except OSError as err:
            raise BagError(f'cannot write {self.path / "metadata.yaml"}: '
                           f'{err.strerror or err}') from err
        self._summary = BagSummary(self.path, counts, start, end)
        return self._summary

    def abort(self) -> None:
        """Close the open file without a summary or ``metadata.yaml`` (never raises)."""
        if self._file is not None:
            self._file.abort()
            self._file = None

    def _write_metadata(self, counts: dict[str, int], start: int, end: int) -> None:
        info = {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': end - start},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(counts.values()),
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                    'offered_qos_profiles': [qos_to_dict(q) for q in t.qos],
                    'type_description_hash': t.rihs01},
                 'message_count': counts[t.name]}
                for t in self._topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [f.path for f in self._files],
            'files': [{'path': f.path,
                       'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                       'duration': {'nanoseconds': f.end_ns - f.start_ns},
                       'message_count': f.message_count} for f in self._files],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': 'jazzy',
        }
        text = dump_yaml({'rosbag2_bagfile_information': info})
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(text, encoding='utf-8')
        tmp.replace(self.path / 'metadata.yaml')

    def _require_open(self) -> McapFileWriter:
        if self._file is None:
            raise BagError(f'{self.path} is not open')
        return self._file

    def __enter__(self) -> BagRecorder:
        """Open the bag."""
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the bag, also after an exception: what was written stays readable."""
        if self._file is not None:
            self.close()


@functools.cache
def _rosbags_version() -> str:
    from importlib.metadata import version

    return version('rosbags')



def mcap_files(bag_dir: str | os.PathLike[str]) -> list[Path]:
    """The ``.mcap`` files of a bag directory in recording order: those ``metadata.yaml``
    lists, else every ``*.mcap`` (split files ``NAME_<i>.mcap`` by ``i``).

    Raises:
        BagError: Not a directory, or no ``.mcap`` file in it.
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory')
    listed = _metadata_files(path)
    if listed:
        return listed

    def key(file: Path) -> tuple[int, str]:
        stem, _, index = file.stem.rpartition('_')
        return (int(index), stem) if index.isdigit() else (-1, file.stem)

    found = sorted(path.glob('*.mcap'), key=key)
    if not found:
        raise BagError(f'{path}: no .mcap file in the directory')
    return found


def _metadata_files(path: Path) -> list[Path]:
    """The files metadata.yaml lists (that exist), or [] if it is absent or unreadable."""
    try:
        info = load_yaml((path / 'metadata.yaml').read_text(encoding='utf-8'))
        names = info['rosbag2_bagfile_information']['relative_file_paths']
        files = [path / str(name) for name in names]
    except (OSError, yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError):
        return []
    return files if files and all(f.is_file() for f in files) else []


def mcap_path(bag_dir: str | os.PathLike[str]) -> Path:
    """The ``.mcap`` file of an unsplit bag (``NAME/NAME.mcap``, else the only ``*.mcap``).

    Raises:
        BagError: No single ``.mcap`` file in the directory.
    """
    files = mcap_files(bag_dir)
    if len(files) != 1:
        raise BagError(f'{bag_dir}: expected one .mcap file, found {len(files)}')
    return files[0]


def damaged(path: str | os.PathLike[str], err: BaseException) -> BagError:
    """The error for a bag that a reader failed on (any exception: damage shows as many)."""
    detail = str(err) or type(err).__name__
    return BagError(f'{path} is damaged or not a bag ({detail}); '
                    f'"dpf_bag recover {path} -o OUT" keeps its intact part')


def _open_reader(bag_dir: str | os.PathLike[str], *, typed: bool = False) -> AnyReader | Reader:
    """An open reader: rosbags' AnyReader to deserialise, its plain rosbag2 Reader for bytes.

    Raises:
        BagError: Not a bag directory, no metadata.yaml, or a reader failure (damage).
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory')
    if not (path / 'metadata.yaml').is_file():
        if not any(path.glob('*.mcap')) and not any(path.glob('*.db3')):
            raise BagError(f'{path} is not a bag (no metadata.yaml, no .mcap file)')
        raise BagError(
            f'{path} has no metadata.yaml; if the recorder was killed, '
            f'rebuild it with: dpf_bag recover {path} (or dpf_record --recover {path})'
        )
    try:
        reader = (AnyReader([path], default_typestore=jazzy_typestore()) if typed
                  else Reader(path))
        reader.open()
    except (AnyReaderError, ReaderError) as err:
        raise BagError(f'cannot read bag {path}: {err}') from err
    except Exception as err:  # a damaged file fails in many ways (TypeError, MemoryError...)
        raise damaged(path, err) from err
    return reader


def _qos_of(connection: Connection) -> tuple[Qos, ...]:
    ext = connection.ext
    return tuple(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else ()


def bag_info(bag_dir: str | os.PathLike[str]) -> BagInfo:
    """Topics, message counts and time range of a bag.

    Raises:
        BagError: Not a readable bag.
    """
    reader = _open_reader(bag_dir)
    try:
        topics: dict[str, BagTopic] = {}
        for conn in reader.connections:
            old = topics.get(conn.topic)
            count = conn.msgcount + (old.message_count if old else 0)
            qos = (old.qos if old else ()) + _qos_of(conn)
            topics[conn.topic] = BagTopic(conn.topic, conn.msgtype, count, qos)
        count = reader.message_count
        # rosbags' end_time is just after the last message
        start, end = (reader.start_time, reader.end_time - 1) if count else (0, 0)
        return BagInfo(Path(bag_dir), start, end, count, topics)
    finally:
        reader.close()


class BagReader:
    """One bag opened once: its topics, raw messages, and deserialisation on demand.

    For readers that decode the common messages themselves and deserialise the rest:
    :meth:`is_standard` says whether a topic's stored definition is the Jazzy one (then the
    package's own CDR decoders apply). A context manager; not thread-safe.

    Raises:
        BagError: Not a readable bag.
    """

    def __init__(self, bag_dir: str | os.PathLike[str]) -> None:
        self.path = Path(bag_dir)
        self._reader = cast('AnyReader', _open_reader(self.path, typed=True))
        self._standard: dict[str, bool] = {}
        topics: dict[str, BagTopic] = {}
        for conn in self._reader.connections:
            old = topics.get(conn.topic)
            count = conn.msgcount + (old.message_count if old else 0)
            qos = (old.qos if old else ()) + _qos_of(conn)
            topics[conn.topic] = BagTopic(conn.topic, conn.msgtype, count, qos)
        self.topics: dict[str, BagTopic] = topics
        """Every topic of the bag."""

    def is_standard(self, topic: str) -> bool:
        """Whether every connection of ``topic`` stores the Jazzy definition of its type."""
        known = self._standard.get(topic)
        if known is None:
            store = jazzy_typestore()
            known = True
            for conn in self._reader.connections:
                if conn.topic != topic:
                    continue
                try:
                    ok = (conn.msgtype in store.fielddefs
                          and conn.msgdef.format.name == 'MSG'
                          and _schema_hash(conn.msgtype, 'ros2msg', conn.msgdef.data)
                          == store.hash_rihs01(conn.msgtype))
                except Exception:  # a definition that does not parse is not the standard one
                    ok = False
                known = known and ok
            self._standard[topic] = known
        return known

    def messages(self, topics: Collection[str]) -> Iterator[BagMessage]:
        """Messages of ``topics`` in timestamp order, data as recorded (a memoryview or bytes).

        Raises:
            BagError: The bag is damaged (also when messages the metadata counts are missing).
        """
        connections = [c for c in self._reader.connections if c.topic in topics]
        if not connections:
            return
        read: dict[int, int] = dict.fromkeys((id(c) for c in connections), 0)
        try:
            for conn, timestamp, data in self._reader.messages(connections):
                read[id(conn)] += 1
                yield BagMessage(conn.topic, conn.msgtype, timestamp, data)
        except (AnyReaderError, ReaderError) as err:
            raise BagError(f'cannot read bag {self.path}: {err}') from err
        except GeneratorExit:
            raise
        except Exception as err:  # damage fails in many ways
            raise damaged(self.path, err) from err
        _check_complete(self.path, connections, read)

    def deserialize(self, data: bytes | memoryview, msgtype: str) -> object:
        """A rosbags message object from the bag's own definition of ``msgtype``.

        Raises:
            BagError: The bytes do not deserialise (a damaged message).
        """
        try:
            return self._reader.deserialize(data, msgtype)
        except Exception as err:  # a damaged message fails in many ways
            raise damaged(self.path, err) from err

    def close(self) -> None:
        """Close the bag."""
        self._reader.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def bag_topics(bag_dir: str | os.PathLike[str]) -> dict[str, str]:
    """The topics of a bag and their message types.

    Raises:
        BagError: Not a readable bag.
    """
    return {name: topic.msgtype for name, topic in bag_info(bag_dir).topics.items()}


def _iter_raw(
    bag_dir: str | os.PathLike[str],
    topics: Collection[str] | None,
    start: int | None,
    stop: int | None,
    deserialize: bool,
) -> Iterator[BagMessage | TypedMessage]:
    reader = _open_reader(bag_dir, typed=deserialize)
    try:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        if not connections:  # the readers read everything when given no connections
            return
        read: dict[int, int] = dict.fromkeys((id(c) for c in connections), 0)
        try:
            for conn, timestamp, data in reader.messages(connections, start=start, stop=stop):
                read[id(conn)] += 1
                if isinstance(reader, AnyReader):
                    yield TypedMessage(
                        conn.topic, conn.msgtype, timestamp, reader.deserialize(data, conn.msgtype)
                    )
                else:
                    yield BagMessage(conn.topic, conn.msgtype, timestamp, bytes(data))
        except (AnyReaderError, ReaderError) as err:
            raise BagError(f'cannot read bag {bag_dir}: {err}') from err
        except GeneratorExit:
            raise
        except Exception as err:  # damage fails in many ways (TypeError, IndexError, ...)
            raise damaged(bag_dir, err) from err
        covers_all = ((start is None or start <= reader.start_time)
                      and (stop is None or stop >= reader.end_time))
        if covers_all:  # a window over the whole bag must read every message counted
            _check_complete(bag_dir, connections, read)
    finally:
        reader.close()


def _check_complete(bag_dir: str | os.PathLike[str], connections: Sequence[Connection],
                    read: Mapping[int, int]) -> None:
    """Every message the metadata counts was read, else the bag is damaged (never silent)."""
    short = [(c.topic, read[id(c)], c.msgcount) for c in connections
             if c.msgcount and read[id(c)] < c.msgcount]
    if short:
        lost = ', '.join(f'{topic}: {n} of {total}' for topic, n, total in short)
        raise BagError(f'{bag_dir} is damaged: messages missing ({lost} could be read); '
                       f'"dpf_bag recover {bag_dir} -o OUT" keeps its intact part')


def read_messages(
    bag_dir: str | os.PathLike[str],
    topics: Collection[str] | None = None,
    *,
    start: int | None = None,
    stop: int | None = None,
) -> Iterator[BagMessage]:
    """Yield ``(topic, msgtype, timestamp_ns, data)`` in timestamp order, data as recorded.

    Messages with equal timestamps keep their recording order within a topic.

    Args:
        bag_dir: The bag directory.
        topics: Only these topics (all when ``None``).
        start: Only messages stamped at or after this time (ns).
        stop: Only messages stamped before this time (ns).

    Raises:
        BagError: Not a readable bag.
    """
    for item in _iter_raw(bag_dir, topics, start, stop, deserialize=False):
        yield cast('BagMessage', item)


def read_deserialized(
    bag_dir: str | os.PathLike[str],
    topics: Collection[str] | None = None,
    *,
    start: int | None = None,
    stop: int | None = None,
) -> Iterator[TypedMessage]:
    """Like :func:`read_messages`, the message deserialised into a rosbags message object.

    The objects are rosbags dataclasses (fields as in the ``.msg``; arrays of numbers are
    numpy arrays), built from the definitions stored in the bag.

    Raises:
        BagError: Not a readable bag, or a message does not deserialise.
    """
    for item in _iter_raw(bag_dir, topics, start, stop, deserialize=True):
        yield cast('TypedMessage', item)


def _bag_is_intact(bag_dir: Path, files: Sequence[Path]) -> bool:
    """metadata.yaml lists the files and each MCAP reads to its footer, every chunk CRC good."""
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    if _metadata_files(bag_dir) != list(files):
        return False
    for file in files:
        try:
            with file.open('rb') as stream:
                records = StreamReader(stream, validate_crcs=True,
                                       record_size_limit=file.stat().st_size).records
                if not any(isinstance(record, Footer) for record in records):
                    return False
        except Exception:  # any damage means: not intact
            return False
    return True


def _schema_hash(name: str, encoding: str, data: str) -> str:
    if encoding == 'ros2msg':
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(data, name))
        return store.hash_rihs01(name)
    typestore = jazzy_typestore()
    if name in typestore.fielddefs:
        return typestore.hash_rihs01(name)
    raise BagError(f'cannot hash schema {name!r} with encoding {encoding!r}')


_MCAP_MAGIC = b'\x89MCAP0\r\n'


def _copy_records(source: Path, recorder: BagRecorder) -> tuple[bool, int]:
    """Copy the complete records of a possibly truncated or damaged MCAP.

    Chunks whose CRC does not match (or that do not decompress) are skipped; a record that
    cannot be read ends the copy. Returns (the file ended early or in a damaged record, the
    number of chunks skipped).

    Raises:
        BagError: The file does not start with the MCAP magic.
    """
    from mcap.records import Channel, Chunk, Footer, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}
    skipped = 0

    def take(record: object) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            schema = schemas.get(record.schema_id)
            if schema is None:
                return
            if not recorder.has_topic(record.topic):
                try:
                    text = schema.data.decode()
                    qos = qos_from_dicts(record.metadata.get('offered_qos_profiles', ''))
                    rihs01 = _schema_hash(schema.name, schema.encoding, text)
                except Exception:  # a damaged schema or channel: its messages are dropped
                    return
                recorder.add_topic(record.topic, schema.name, qos=qos, msgdef=text,
                                   rihs01=rihs01)
            topics[record.id] = record.topic
        elif isinstance(record, Message):
            topic = topics.get(record.channel_id)
            if topic is not None:
                recorder.write(topic, record.log_time, record.data)

    with source.open('rb') as stream:
        if stream.read(len(_MCAP_MAGIC)) != _MCAP_MAGIC:
            raise BagError(f'{source} is not an MCAP file')
        reader = StreamReader(stream, skip_magic=True, emit_chunks=True,
                              record_size_limit=source.stat().st_size)
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return False, skipped
            except Exception:  # a torn record: EndOfFile, struct.error, a bad string, ...
                return True, skipped
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:  # a damaged chunk: CRC mismatch, bad compression, ...
                    skipped += 1
                    continue
                for item in inner:
                    take(item)
            elif isinstance(record, Footer):
                return False, skipped
            else:
                take(record)


def recover_bag(
    bag_dir: str | os.PathLike[str], *, output: str | os.PathLike[str] | None = None
) -> RecoverResult:
    """Make a bag usable after its recorder died: rebuild summary, index and metadata.

    Reads the ``.mcap`` files (every file of a split bag, in order) front to back,
    leniently, and copies every complete chunk into one new (unsplit) bag; a torn last chunk
    is dropped, and so is everything after a damaged record in a file. An intact bag
    (``metadata.yaml`` listing its files, each MCAP with a summary) is left alone unless
    ``output`` is given.

    Args:
        bag_dir: The damaged bag directory.
        output: Write the rebuilt bag to this new directory and leave ``bag_dir`` untouched.
            Without it the rebuild replaces the bag in place and the damaged file is kept as
            ``NAME.mcap.damaged`` (each file of a split bag so; ``backup`` names the last).

    Raises:
        BagError: No ``.mcap`` in ``bag_dir``, or it does not start like an MCAP file.
    """
    path = Path(bag_dir)
    sources = mcap_files(path)
    if output is None and _bag_is_intact(path, sources):
        info = bag_info(path)
        counts = {name: t.message_count for name, t in info.topics.items()}
        return RecoverResult(path, False, counts, False, None)

    if output is not None:
        target = Path(output)
        work_root: Path | None = None
    else:
        work_root = path.parent / f'.{path.name}.recover'
        if work_root.exists():
            shutil.rmtree(work_root)
        work_root.mkdir()
        target = work_root / path.name

    recorder = BagRecorder(target, chunk_size=2**20, flush_interval=0.0)
    recorder.open()
    try:
        truncated, skipped = False, 0
        for source in sources:
            cut, lost = _copy_records(source, recorder)
            truncated, skipped = truncated or cut, skipped + lost
        if not recorder.topics:
            raise BagError(f'{path}: nothing to recover (no complete schema, channel or '
                           f'message in {", ".join(s.name for s in sources)})')
    except BaseException:
        recorder.abort()
        shutil.rmtree(work_root or target, ignore_errors=True)
        raise
    summary = recorder.close()

    if work_root is None:
        return RecoverResult(target, True, summary.message_counts, truncated, None, skipped)

    for source in sources:
        backup = source.with_name(source.name + '.damaged')
        source.replace(backup)
    (path / 'metadata.yaml').unlink(missing_ok=True)
    for item in target.iterdir():
        item.replace(path / item.name)
    shutil.rmtree(work_root)
    return RecoverResult(path, True, summary.message_counts, truncated, backup, skipped)


def format_counts(counts: Mapping[str, int]) -> list[str]:
    """Lines ``topic: count`` sorted by topic, for summaries printed by the tools."""
    width = max((len(topic) for topic in counts), default=0)
    return [f'{topic:<{width}}  {counts[topic]}' for topic in sorted(counts)]

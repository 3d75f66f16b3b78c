"""Writing a rosbag2 bag with MCAP storage: :class:`BagRecorder` and ``metadata.yaml``.

The bag is readable by ``ros2 bag``, Foxglove, rosbags and ``mcap``/``mcap_ros2``: every
channel carries its full message definition (``ros2msg``), its RIHS01 type hash and its QoS;
chunks may be zstd or lz4 compressed and carry a CRC32. The MCAP files are written by
:class:`~dpf_control.bags.mcap_writer.McapFileWriter`; ``metadata.yaml`` (rosbag2 format
version 9) by :func:`write_metadata`, which :mod:`dpf_control.bags.recovery` also uses.

Crash safety: :class:`BagRecorder` closes an MCAP chunk whenever it holds ``chunk_size``
bytes or ``flush_interval`` seconds have passed since the last flush, and flushes the file
after every chunk (and a new file's header at once). A recorder killed with SIGKILL therefore
loses at most the open chunk; :func:`~dpf_control.bags.recovery.recover_bag` rebuilds a
complete bag from the intact chunks.

Example, a round trip::

    with BagRecorder('out/run1') as rec:
        rec.add_topic('/desired_speed', 'std_msgs/msg/Float64')
        rec.write('/desired_speed', 1_000_000_000, cdr_bytes)
    for topic, msgtype, t_ns, data in read_messages('out/run1'):
        ...
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, cast

from rosbags.interfaces import Qos

from dpf_control.bags.bag_qos import qos_to_dict
from dpf_control.bags.errors import BagError
from dpf_control.bags.mcap_writer import COMPRESSIONS, McapError, McapFileWriter
from dpf_control.bags.metadata import dump_yaml
from dpf_control.bags.typestore import jazzy_typestore, rosbags_version

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    'DEFAULT_CHUNK_SIZE',
    'DEFAULT_FLUSH_INTERVAL',
    'MAX_CHUNK_SIZE',
    'BagRecorder',
    'BagSummary',
    'FileStats',
    'TopicRecord',
    'write_metadata',
]

DEFAULT_CHUNK_SIZE = 256 * 1024
"""Bytes of messages per MCAP chunk."""

DEFAULT_FLUSH_INTERVAL = 1.0
"""Seconds after which a non-empty chunk is closed and flushed even if not full."""

MAX_CHUNK_SIZE = 64 * 2**20
"""The largest chunk size accepted (bytes)."""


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



class TopicRecord(NamedTuple):
    """A topic as a bag stores it: definition, hash and offered QoS."""

    name: str
    msgtype: str
    msgdef: str
    """Full ``ros2msg`` (or ``ros2idl``) definition."""
    rihs01: str
    qos: tuple[Qos, ...]


class FileStats(NamedTuple):
    """One MCAP file of a bag as ``metadata.yaml`` lists it."""

    path: str
    """The file name, relative to the bag directory."""
    start_ns: int
    end_ns: int
    message_count: int


def write_metadata(bag_dir: str | os.PathLike[str], topics: Iterable[TopicRecord],
                   counts: Mapping[str, int], files: Sequence[FileStats],
                   custom_data: Mapping[str, str] | None = None) -> None:
    """Write ``metadata.yaml`` (rosbag2 format version 9) for ``files`` holding ``topics``
    with ``counts`` messages; atomically (a temporary file renamed).

    Raises:
        OSError: It cannot be written.
    """
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    topic_list = list(topics)
    info = {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(counts.get(t.name, 0) for t in topic_list),
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                'offered_qos_profiles': [qos_to_dict(q) for q in t.qos],
                'type_description_hash': t.rihs01},
             'message_count': counts.get(t.name, 0)}
            for t in topic_list],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [{'path': f.path,
                   'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                   'duration': {'nanoseconds': f.end_ns - f.start_ns},
                   'message_count': f.message_count} for f in files],
        'custom_data': dict(custom_data or {}) or None,
        'ros_distro': 'jazzy',
    }
    path = Path(bag_dir)
    text = dump_yaml({'rosbag2_bagfile_information': info})
    tmp = path / 'metadata.yaml.tmp'
    tmp.write_text(text, encoding='utf-8')
    tmp.replace(path / 'metadata.yaml')


def file_metadata(name: str, count: int) -> dict[str, dict[str, str]]:
    """The ``rosbag2`` Metadata record rosbag2 writes into each MCAP file."""
    return {'rosbag2': {'serialized_metadata': dump_yaml(
        {'relative_file_paths': [name], 'message_count': count})}}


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
        if not 0 < chunk_size <= MAX_CHUNK_SIZE:
            raise ValueError(f'chunk_size must be in (0, {MAX_CHUNK_SIZE}], got {chunk_size}')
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
        self._files: list[FileStats] = []
        self._topics: dict[str, TopicRecord] = {}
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
                                    library=f'dpf_control, rosbags {rosbags_version()}')
        except McapError as err:
            raise BagError(str(err)) from err
        schemas: dict[str, int] = {}
        for topic in self._topics.values():
            self._add_channel(writer, schemas, topic)
        self._file = writer
        self._schemas = schemas

    @staticmethod
    def _add_channel(writer: McapFileWriter, schemas: dict[str, int], topic: TopicRecord) -> int:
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
        spec = TopicRecord(topic, msgtype, msgdef, rihs01, tuple(qos))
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
        self._files.append(FileStats(writer.path.name, start, end, count))
        writer.close(file_metadata(writer.path.name, count))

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
            write_metadata(self.path, self._topics.values(), counts, self._files,
                           self.custom_data)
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


"""Rosbag2 bags with MCAP storage: writing, reading and recovery.

Shared by ``dpf_record``, ``dpf_replay``, the offline evaluator and the scenario runner. The
module needs no ROS installation: it is built on ``rosbags`` (rosbag2 directory, metadata, the
message definitions of the ``ros2_jazzy`` typestore) and ``mcap`` (lenient streaming read of a
truncated file).

A bag is a directory ``NAME/`` holding ``metadata.yaml`` and ``NAME.mcap`` (rosbag2 format
version 9), readable by ``ros2 bag``, Foxglove, rosbags and ``mcap``/``mcap_ros2``: every
connection carries its full message definition (``ros2msg``) and its RIHS01 type hash.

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
import os
import shutil
import struct
import sys
import time
from array import array
from collections import defaultdict
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from io import BytesIO
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, NamedTuple, cast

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
from rosbags.rosbag2 import Reader, ReaderError, Writer, WriterError
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

__all__ = [
    'DEFAULT_CHUNK_SIZE',
    'DEFAULT_FLUSH_INTERVAL',
    'BagError',
    'BagInfo',
    'BagMessage',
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
"""Bytes of messages per MCAP chunk (at most 1 MiB, rosbags' own limit)."""

DEFAULT_FLUSH_INTERVAL = 1.0
"""Seconds after which a non-empty chunk is closed and flushed even if not full."""

_MAX_CHUNK_SIZE = 2**20

_MESSAGE_HEADER = struct.Struct('<BQHIQQ')
"""MCAP Message record: opcode, length, channel id, sequence, log time, publish time."""
_CHUNK_HEADER = struct.Struct('<BQQQQIIQ')
_INDEX_HEADER = struct.Struct('<BQHI')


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


def _new_chunk() -> PendingChunk:
    """An empty chunk whose message index per channel is a flat ``array('Q')`` of (timestamp,
    offset) pairs: no tuple per message for the garbage collector to track."""
    return PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(lambda: array('Q')))


class _ChunkedMcapWriter(McapWriter):
    """rosbags' MCAP storage (uncompressed) with a configurable chunk size and a flush after
    every chunk; messages and chunks are written by its own faster code (byte for byte the
    same file)."""

    chunk_size = DEFAULT_CHUNK_SIZE

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        if self.compression:
            raise ValueError('BagRecorder writes uncompressed MCAP only')
        self.chunk = _new_chunk()

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Append one message to the open chunk (see :meth:`write_many`)."""
        self.write_many(((connection.id, timestamp, data),))

    def write_many(self, messages: Iterable[tuple[int, int, bytes | memoryview]]) -> None:
        """Append Message records (opcode 0x05) of ``(channel id, timestamp, data)`` to the
        open chunk, closing it whenever it is full.

        The same records and index entries as rosbags' own ``write``, with one packed header
        instead of five small writes: with the chunks written, ~0.9 µs per message in batches
        against 3.4 µs with rosbags' Writer (`make bench`, ros.mcap_write).
        """
        pack, size = _MESSAGE_HEADER.pack, self.chunk_size
        stats = self.channel_stats
        chunk = self.chunk
        bio, index = chunk.bio, chunk.msgs
        lo, hi = chunk.message_start_time, chunk.message_end_time
        for cid, t, data in messages:
            if t < lo:
                lo = t
            if t > hi:
                hi = t
            stats[cid] += 1
            entries = index[cid]
            entries.append(t)
            entries.append(bio.tell())
            # opcode, record length, channel id, sequence, log time, publish time
            bio.write(pack(0x05, 22 + len(data), cid, 0, t, t))
            bio.write(data)
            if bio.tell() >= size:
                self._set_times(lo, hi)
                self.close_chunk()
                chunk = self.chunk
                bio, index = chunk.bio, chunk.msgs
                lo, hi = chunk.message_start_time, chunk.message_end_time
        self._set_times(lo, hi)

    def _set_times(self, lo: int, hi: int) -> None:
        """The open chunk's message time range is [lo, hi]; widen the bag's."""
        self.chunk.message_start_time, self.chunk.message_end_time = lo, hi
        self.message_start_time = min(self.message_start_time, lo)
        self.message_end_time = max(self.message_end_time, hi)

    def close_chunk(self) -> None:
        """Write the open chunk and its message index, then flush the file.

        rosbags' records (Chunk 0x06, Message Index 0x07, the Chunk Index entry kept for the
        summary) written with packed headers and without copying the chunk's records.
        """
        chunk, bio = self.chunk, self.bio
        start, end = chunk.message_start_time, chunk.message_end_time
        records = chunk.bio.getbuffer()
        size = len(records)
        chunk_start = bio.tell()
        # opcode, length, message start and end time, uncompressed size and CRC (none),
        # compression (empty string), compressed size; then the records
        bio.write(_CHUNK_HEADER.pack(0x06, 40 + size, start, end, size, 0, 0, size))
        bio.write(records)
        records.release()
        chunk_end = bio.tell()
        offsets = []
        for cid, entries in chunk.msgs.items():
            offsets.append(cid)
            offsets.append(bio.tell())
            # opcode, length, channel id, byte length of the (timestamp, offset) pairs
            n = 8 * len(entries)
            bio.write(_INDEX_HEADER.pack(0x07, 6 + n, cid, n))
            if sys.byteorder != 'little':
                entries.byteswap()
            bio.write(entries.tobytes())
        entry = BytesIO()  # Chunk Index content: times, position, message index offsets, sizes
        entry.write(struct.pack('<QQQQI', start, end, chunk_start, chunk_end - chunk_start,
                                5 * len(offsets)))
        entry.write(struct.pack('<' + 'HQ' * (len(offsets) // 2), *offsets))
        entry.write(struct.pack('<QIQQ', bio.tell() - chunk_end, 0, size, size))
        self.chunks.append(entry)
        self.chunk = _new_chunk()
        bio.flush()

    def flush_chunk(self) -> None:
        """Close the open chunk if it holds messages (schemas alone wait for messages)."""
        if self.chunk.msgs:
            self.close_chunk()


class _Writer(Writer):
    """rosbags' rosbag2 writer using :class:`_ChunkedMcapWriter`."""

    STORAGE_PLUGINS: ClassVar = {
        **Writer.STORAGE_PLUGINS,
        StoragePlugin.MCAP: _ChunkedMcapWriter,
    }

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """``Writer.write`` without its checks (see :meth:`write_many`)."""
        self.write_many(((connection.id, timestamp, data),))

    def write_many(self, messages: Iterable[tuple[int, int, bytes | memoryview]]) -> None:
        """Write ``(connection id, timestamp, data)`` messages without ``Writer.write``'s
        checks, which :class:`BagRecorder` makes once per topic (the connection check is a
        linear search comparing dataclasses). The storage keeps the counts and the time
        range (:meth:`sync`)."""
        cast('_ChunkedMcapWriter', self.storage).write_many(messages)

    def sync(self) -> None:
        """Copy the storage's message counts and time range into the writer's."""
        storage = cast('_ChunkedMcapWriter', self.storage)
        self.counts.update(storage.channel_stats)
        self.min_timestamp = storage.message_start_time
        self.max_timestamp = storage.message_end_time

    def close(self) -> None:
        """Close the storage and write ``metadata.yaml`` (rosbags), with the counts synced."""
        if self.storage is not None:
            self.sync()
        super().close()


class BagRecorder:
    """Writes serialized messages to a new rosbag2 MCAP bag; usable without ROS.

    Topics are added with :meth:`add_topic` (message definition and hash from the Jazzy
    typestore unless given), messages written with :meth:`write` in any thread-confined way
    (not thread-safe). :meth:`close` writes the summary and ``metadata.yaml``; also a context
    manager, which closes on any exit so that everything written stays readable.

    Args:
        path: The bag directory to create; must not exist.
        chunk_size: Bytes per MCAP chunk, at most 1 MiB.
        flush_interval: Close and flush a non-empty chunk after this many seconds (checked on
            every :meth:`write`; call :meth:`flush` from a timer when messages may stop).
            ``0`` flushes only full chunks.
        typestore: Source of message definitions, default :func:`jazzy_typestore`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval: float = DEFAULT_FLUSH_INTERVAL,
        typestore: Typestore | None = None,
    ) -> None:
        if not 0 < chunk_size <= _MAX_CHUNK_SIZE:
            raise ValueError(f'chunk_size must be in (0, {_MAX_CHUNK_SIZE}], got {chunk_size}')
        if flush_interval < 0.0:
            raise ValueError(f'flush_interval must be >= 0, got {flush_interval}')
        self.path = Path(path)
        self.chunk_size = chunk_size
        self.flush_interval = flush_interval
        self.typestore = typestore or jazzy_typestore()
        self._writer: _Writer | None = None
        self._connections: dict[str, Connection] = {}
        self._last_flush = 0.0
        self._summary: BagSummary | None = None

    @property
    def is_open(self) -> bool:
        """Whether the bag is open for writing."""
        return self._writer is not None

    @property
    def topics(self) -> dict[str, str]:
        """Added topics and their message types."""
        return {topic: conn.msgtype for topic, conn in self._connections.items()}

    def open(self) -> None:
        """Create the bag directory and the ``.mcap`` file.

        Raises:
            BagError: The path exists or cannot be created.
        """
        if self._writer is not None or self._summary is not None:
            raise BagError(f'{self.path}: BagRecorder can be opened once')
        try:
            writer = _Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            writer.open()
        except (WriterError, OSError) as err:
            raise BagError(f'cannot create bag {self.path}: {err}') from err
        cast('_ChunkedMcapWriter', writer.storage).chunk_size = self.chunk_size
        self._writer = writer
        self._last_flush = time.monotonic()

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` was added."""
        return topic in self._connections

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
        if topic in self._connections:
            raise BagError(f'topic {topic} was already added')
        if (msgdef is None or rihs01 is None) and msgtype not in self.typestore.fielddefs:
            raise BagError(f'message type {msgtype!r} of {topic} is not in the typestore')
        try:
            self._connections[topic] = writer.add_connection(
                topic,
                msgtype,
                typestore=self.typestore,
                msgdef=msgdef,
                rihs01=rihs01,
                offered_qos_profiles=list(qos),
            )
        except WriterError as err:
            raise BagError(f'cannot add {topic}: {err}') from err

    def write(self, topic: str, timestamp: int, data: bytes | memoryview) -> None:
        """Append one serialized message of an added topic, stamped ``timestamp`` (ns).

        Raises:
            BagError: Bag not open or topic not added.
        """
        self.write_many(((topic, timestamp, data),))

    def write_many(self, messages: Iterable[tuple[str, int, bytes | memoryview]]) -> None:
        """Append serialized messages ``(topic, timestamp, data)`` of added topics, in order.

        Raises:
            BagError: Bag not open or a topic not added (nothing of ``messages`` written).
        """
        writer = self._writer
        if writer is None:
            raise BagError(f'{self.path} is not open')
        connections = self._connections
        try:
            batch = [(connections[topic].id, t, data) for topic, t, data in messages]
        except KeyError as err:
            raise BagError(f'topic {err.args[0]} was not added') from None
        writer.write_many(batch)
        if self.flush_interval and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and flush it to the file."""
        writer = self._require_open()
        cast('_ChunkedMcapWriter', writer.storage).flush_chunk()
        self._last_flush = time.monotonic()

    def message_counts(self) -> dict[str, int]:
        """Messages written so far per added topic."""
        if self._writer is None:
            return dict(self._summary.message_counts) if self._summary else {}
        self._writer.sync()
        counts = self._writer.counts
        return {topic: counts[conn.id] for topic, conn in self._connections.items()}

    def close(self) -> BagSummary:
        """Write the open chunk, the MCAP summary and ``metadata.yaml``; idempotent."""
        if self._summary is not None:
            return self._summary
        writer = self._require_open()
        counts = self.message_counts()
        start, end = writer.min_timestamp, writer.max_timestamp
        if not any(counts.values()):
            start = end = 0
        try:
            writer.close()
        except (WriterError, OSError) as err:
            raise BagError(f'cannot close bag {self.path}: {err}') from err
        finally:
            self._writer = None
        self._summary = BagSummary(self.path, counts, start, end)
        return self._summary

    def _require_open(self) -> _Writer:
        if self._writer is None:
            raise BagError(f'{self.path} is not open')
        return self._writer

    def __enter__(self) -> BagRecorder:
        """Open the bag."""
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the bag, also after an exception: what was written stays readable."""
        if self._writer is not None:
            self.close()


def mcap_path(bag_dir: str | os.PathLike[str]) -> Path:
    """The ``.mcap`` file of a bag directory (``NAME/NAME.mcap``, else the only ``*.mcap``).

    Raises:
        BagError: No single ``.mcap`` file in the directory.
    """
    path = Path(bag_dir)
    expected = path / f'{path.name}.mcap'
    if expected.is_file():
        return expected
    found = sorted(path.glob('*.mcap'))
    if len(found) != 1:
        raise BagError(f'{path}: expected one .mcap file, found {len(found)}')
    return found[0]


def _open_reader(bag_dir: str | os.PathLike[str], *, typed: bool = False) -> AnyReader | Reader:
    """An open reader: rosbags' AnyReader to deserialise, its plain rosbag2 Reader for bytes."""
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory')
    if not (path / 'metadata.yaml').is_file():
        raise BagError(
            f'{path} has no metadata.yaml; if the recorder was killed, '
            f'rebuild it with: dpf_record --recover {path}'
        )
    reader = AnyReader([path], default_typestore=jazzy_typestore()) if typed else Reader(path)
    try:
        reader.open()
    except (AnyReaderError, ReaderError, OSError) as err:
        raise BagError(f'cannot read bag {path}: {err}') from err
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
        try:
            for conn, timestamp, data in reader.messages(connections, start=start, stop=stop):
                if isinstance(reader, AnyReader):
                    yield TypedMessage(
                        conn.topic, conn.msgtype, timestamp, reader.deserialize(data, conn.msgtype)
                    )
                else:
                    yield BagMessage(conn.topic, conn.msgtype, timestamp, bytes(data))
        except (AnyReaderError, ReaderError) as err:
            raise BagError(f'cannot read bag {bag_dir}: {err}') from err
    finally:
        reader.close()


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


def _bag_is_intact(bag_dir: Path, mcap_file: Path) -> bool:
    """metadata.yaml present and the MCAP ends with a footer and a summary."""
    from mcap.reader import make_reader

    if not (bag_dir / 'metadata.yaml').is_file():
        return False
    try:
        with mcap_file.open('rb') as stream:
            return make_reader(stream).get_summary() is not None
    except Exception:  # any malformed tail means: not intact
        return False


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


def _copy_records(source: Path, recorder: BagRecorder) -> bool:
    """Copy the complete records of a possibly truncated MCAP; True if it was truncated.

    Raises:
        BagError: The file does not start with the MCAP magic.
    """
    from mcap.records import Channel, Footer, Message, Schema
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2.metadata import parse_qos

    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}
    with source.open('rb') as stream:
        if stream.read(len(_MCAP_MAGIC)) != _MCAP_MAGIC:
            raise BagError(f'{source} is not an MCAP file')
        reader = StreamReader(stream, skip_magic=True, record_size_limit=source.stat().st_size)
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return False
            except Exception:  # a torn record: EndOfFile, struct.error, a bad string, ...
                return True
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                schema = schemas.get(record.schema_id)
                if schema is None:
                    continue
                if not recorder.has_topic(record.topic):
                    text = schema.data.decode()
                    recorder.add_topic(
                        record.topic,
                        schema.name,
                        qos=parse_qos(record.metadata.get('offered_qos_profiles', '')),
                        msgdef=text,
                        rihs01=_schema_hash(schema.name, schema.encoding, text),
                    )
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                topic = topics.get(record.channel_id)
                if topic is not None:
                    recorder.write(topic, record.log_time, record.data)
            elif isinstance(record, Footer):
                return False


def recover_bag(
    bag_dir: str | os.PathLike[str], *, output: str | os.PathLike[str] | None = None
) -> RecoverResult:
    """Make a bag usable after its recorder died: rebuild summary, index and metadata.

    Reads the ``.mcap`` front to back, leniently, and copies every complete chunk into a new
    bag; a torn last chunk is dropped. An intact bag (``metadata.yaml`` present, MCAP with a
    summary) is left alone unless ``output`` is given.

    Args:
        bag_dir: The damaged bag directory.
        output: Write the rebuilt bag to this new directory and leave ``bag_dir`` untouched.
            Without it the rebuild replaces the bag in place and the damaged file is kept as
            ``NAME.mcap.damaged``.

    Raises:
        BagError: No ``.mcap`` in ``bag_dir``, or it does not start like an MCAP file.
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory')
    source = mcap_path(path)
    if output is None and _bag_is_intact(path, source):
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

    recorder = BagRecorder(target, chunk_size=_MAX_CHUNK_SIZE, flush_interval=0.0)
    recorder.open()
    try:
        truncated = _copy_records(source, recorder)
    except BaseException:
        recorder.close()
        shutil.rmtree(work_root or target, ignore_errors=True)
        raise
    summary = recorder.close()

    if work_root is None:
        return RecoverResult(target, True, summary.message_counts, truncated, None)

    backup = source.with_name(source.name + '.damaged')
    source.replace(backup)
    for item in target.iterdir():
        item.replace(path / item.name)
    shutil.rmtree(work_root)
    return RecoverResult(path, True, summary.message_counts, truncated, backup)


def format_counts(counts: Mapping[str, int]) -> list[str]:
    """Lines ``topic: count`` sorted by topic, for summaries printed by the tools."""
    width = max((len(topic) for topic in counts), default=0)
    return [f'{topic:<{width}}  {counts[topic]}' for topic in sorted(counts)]

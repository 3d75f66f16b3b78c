"""Reading rosbag2 bags: topics, counts, raw and deserialised messages.

Built on ``rosbags`` (its public readers and the message definitions of the ``ros2_jazzy``
typestore); needs no ROS installation. Reads bags with MCAP storage (split, compressed) and
sqlite3 bags.

Damage: any failure of a reader on a bag (a truncated or corrupted file, a CRC mismatch, fewer
messages than the metadata counts) is raised as one :class:`~dpf_control.bags.errors.BagError`
naming the bag (:func:`~dpf_control.bags.errors.damaged`), never as the reader's own
exception and never as a silently shorter read.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import ConnectionExtRosbag2, Qos, QosDurability
from rosbags.rosbag2 import Reader, ReaderError

from dpf_control.bags.errors import BagError, damaged
from dpf_control.bags.typestore import jazzy_typestore, schema_hash

if TYPE_CHECKING:
    from rosbags.interfaces import Connection

__all__ = [
    'BagInfo',
    'BagMessage',
    'BagReader',
    'BagTopic',
    'TypedMessage',
    'bag_info',
    'bag_topics',
    'read_deserialized',
    'read_messages',
]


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
                          and schema_hash(conn.msgtype, 'ros2msg', conn.msgdef.data)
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

    def deserialize(self, data: bytes | memoryview, msgtype: str) -> Any:
        """A rosbags message object from the bag's own definition of ``msgtype`` (a class
        rosbags generates from the bag's definitions at run time: ``Any`` to the type checker).

        Raises:
            BagError: The bytes do not deserialise (a damaged message).
        """
        try:
            return self._reader.deserialize(cast(bytes, data), msgtype)  # a view reads too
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


"""What a recording is asked to do: :class:`RecordOptions`, checked when it is made (no rclpy).

The recorder node (:class:`dpf_control.ros.recorder.RecorderNode`) takes one
:class:`RecordOptions`; ``dpf_record`` / ``dpf_bag record`` build it from their command line
(their argument types use the same checks, so a bad value is a usage error naming the option).
Topic names are checked by the node, which resolves them in its namespace (rcl's rules).

Split floors: a split file shorter than :data:`MIN_SPLIT_SIZE` bytes or
:data:`MIN_SPLIT_DURATION` seconds is refused. Each file repeats every topic's schema and
channel and closes with its own index and summary, and every split costs a file closed and
one opened while messages wait: ``--max-bag-size 1`` (a file per message) made the recorder
fall so far behind that the middleware dropped 93 % of the odometry. At the floors a file
holds mostly messages and the package's full loop splits at most a few times a second.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import yaml

from dpf_control.bags import topics as tp
from dpf_control.bags.mcap_writer import COMPRESSIONS
from dpf_control.bags.writer import DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_INTERVAL, MAX_CHUNK_SIZE

__all__ = [
    'DEFAULT_BATCH',
    'DEFAULT_CLOCK_WAIT',
    'DEFAULT_DEPTH',
    'DEFAULT_DISCOVERY_PERIOD',
    'MIN_SPLIT_DURATION',
    'MIN_SPLIT_SIZE',
    'QosOverride',
    'RecordOptions',
    'TimeSource',
    'check_split_duration',
    'check_split_size',
    'load_qos_overrides',
]

TimeSource = Literal['auto', 'sim', 'wall']

DEFAULT_DEPTH = 1000
"""History depth of the recorder's subscriptions: bursts up to this size are not lost."""

DEFAULT_DISCOVERY_PERIOD = 0.5
"""Seconds between graph checks for newly appearing topics."""

DEFAULT_BATCH = 256
"""In-process messages written together (see ``RecorderNode.record``)."""

DEFAULT_CLOCK_WAIT = 2.0
"""Seconds ``auto`` waits for a first ``/clock`` before falling back to wall time."""

MIN_SPLIT_SIZE = 64 * 1024
"""The smallest ``max_bag_size`` (bytes) accepted, other than 0 (no split by size)."""

MIN_SPLIT_DURATION = 1.0
"""The smallest ``max_bag_duration`` (s of stamps) accepted, other than 0 (no split by time)."""


def check_split_size(value: int) -> int:
    """``value`` if it is 0 (no split) or at least :data:`MIN_SPLIT_SIZE` bytes.

    Raises:
        ValueError: Why not.
    """
    if isinstance(value, bool) or not isinstance(value, int) or (
            value != 0 and value < MIN_SPLIT_SIZE):
        raise ValueError(f'max_bag_size must be 0 (no split) or at least {MIN_SPLIT_SIZE} '
                         f'bytes (64k), not {value!r}')
    return value


def check_split_duration(value: float) -> float:
    """``value`` if it is 0 (no split) or at least :data:`MIN_SPLIT_DURATION` seconds.

    Raises:
        ValueError: Why not.
    """
    if not (isinstance(value, (int, float)) and math.isfinite(value)
            and (value == 0.0 or value >= MIN_SPLIT_DURATION)):
        raise ValueError(f'max_bag_duration must be 0 (no split) or at least '
                         f'{MIN_SPLIT_DURATION:g} s, not {value!r}')
    return float(value)


class QosOverride(NamedTuple):
    """The QoS the recorder subscribes a topic with (a ``--qos-profile-overrides-path`` entry)."""

    reliable: bool = True
    transient_local: bool = False
    depth: int = DEFAULT_DEPTH
    keep_all: bool = False


_QOS_KEYS = {'history', 'depth', 'reliability', 'durability'}
_QOS_IGNORED = {'deadline', 'lifespan', 'liveliness', 'liveliness_lease_duration',
                'avoid_ros_namespace_conventions'}


def load_qos_overrides(path: str | os.PathLike[str]) -> dict[str, QosOverride]:
    """Read a rosbag2 QoS overrides file: ``/topic: {reliability: best_effort, durability:
    transient_local, history: keep_last, depth: 10}`` per topic (deadline, lifespan and
    liveliness are accepted and ignored).

    Raises:
        ValueError: Unreadable, not a mapping of topics to QoS, or a bad value (named).
    """
    file = Path(path)
    try:
        doc = yaml.safe_load(file.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ValueError(f'cannot read {file}: {err}') from err
    if not isinstance(doc, dict):
        raise ValueError(f'{file}: expected a mapping of topic names to QoS profiles')
    out = {}
    for topic, profile in doc.items():
        if not isinstance(topic, str) or not isinstance(profile, dict):
            raise ValueError(f'{file}: {topic!r} must map a topic name to a QoS mapping')
        unknown = set(profile) - _QOS_KEYS - _QOS_IGNORED
        if unknown:
            raise ValueError(f'{file}: {topic}: unknown QoS keys {sorted(unknown)}')

        def choice(key: str, values: tuple[str, ...], default: str,
                   profile: dict[str, Any] = profile, topic: str = topic) -> str:
            value = str(profile.get(key, default)).lower()
            if value not in values:
                raise ValueError(f'{file}: {topic}: {key} must be one of {values}, not {value!r}')
            return value

        reliability = choice('reliability', ('reliable', 'best_effort', 'system_default'),
                             'reliable')
        durability = choice('durability', ('volatile', 'transient_local', 'system_default'),
                            'volatile')
        history = choice('history', ('keep_last', 'keep_all', 'system_default'), 'keep_last')
        depth = profile.get('depth', DEFAULT_DEPTH)
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
            raise ValueError(f'{file}: {topic}: depth must be an integer >= 0, not {depth!r}')
        out[topic] = QosOverride(reliability != 'best_effort', durability == 'transient_local',
                                 depth or DEFAULT_DEPTH, history == 'keep_all')
    return out


def _finite(name: str, value: float, *, positive: bool = False) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0
            and (value > 0.0 or not positive)):
        raise ValueError(f'{name} must be a finite number {"> 0" if positive else ">= 0"}, '
                         f'not {value}')
    return float(value)


@dataclass(frozen=True)
class RecordOptions:
    """One recording: where to, what, in which time base, how it is written.

    Args:
        output: The bag directory to create (must not exist).
        topics: Topic names to record; ``None`` records the package's topics (with
            ``/clock``), or none when ``regex`` is given.
        all_topics: Record every topic that appears (not hidden).
        regex: Also record every topic whose name matches (``re.search``).
        exclude: Do not record topics whose name matches.
        in_process: Topics of the package handed over in process (``RecorderNode.record``):
            recorded but not subscribed.
        time_source: ``auto``, ``sim`` or ``wall`` (see :mod:`dpf_control.ros.recorder`).
        qos_overrides: Topic -> QoS to subscribe with and to store.
        compression: MCAP chunk compression, ``''``, ``'zstd'`` or ``'lz4'``.
        max_bag_size: Split when a file holds this many bytes (0, or >= :data:`MIN_SPLIT_SIZE`).
        max_bag_duration: Split after this many seconds of stamps (0, or >=
            :data:`MIN_SPLIT_DURATION`).
        chunk_size: Bytes per MCAP chunk (at most 64 MiB).
        flush_interval: Seconds after which received messages are flushed to the file (what
            a SIGKILL can lose).
        depth: History depth of each subscription.
        discovery_period: Seconds between graph checks (> 0).
        clock_wait: Seconds ``auto`` waits for a first ``/clock``.
        batch: In-process messages queued before they are written.

    Raises:
        ValueError: A bad value, named.
    """

    output: Path
    topics: tuple[str, ...] | None = None
    all_topics: bool = False
    regex: str | None = None
    exclude: str | None = None
    in_process: tuple[str, ...] = ()
    time_source: TimeSource = 'auto'
    qos_overrides: Mapping[str, QosOverride] = field(default_factory=dict)
    compression: str = ''
    max_bag_size: int = 0
    max_bag_duration: float = 0.0
    chunk_size: int = DEFAULT_CHUNK_SIZE
    flush_interval: float = DEFAULT_FLUSH_INTERVAL
    depth: int = DEFAULT_DEPTH
    discovery_period: float = DEFAULT_DISCOVERY_PERIOD
    clock_wait: float = DEFAULT_CLOCK_WAIT
    batch: int = DEFAULT_BATCH

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, 'output', Path(self.output))
        if self.topics is not None:
            set_(self, 'topics', tuple(_names('topics', self.topics)))
        set_(self, 'in_process', tuple(_names('in_process', self.in_process)))
        unknown = sorted(name for name in self.in_process if tp.topic_spec(name) is None)
        if unknown:
            raise ValueError('in_process topics must be the package\'s topics '
                             f'({", ".join(s.name for s in tp.DEFAULT_TOPICS)}), '
                             f'not {unknown}')
        for name in ('regex', 'exclude'):
            pattern = getattr(self, name)
            if pattern is not None:
                try:
                    re.compile(pattern)
                except (re.error, TypeError) as err:
                    raise ValueError(f'bad topic regex {pattern!r}: {err}') from err
        if self.time_source not in ('auto', 'sim', 'wall'):
            raise ValueError("time_source must be 'auto', 'sim' or 'wall', "
                             f'not {self.time_source!r}')
        if self.compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of {COMPRESSIONS[1:]} or empty, '
                             f'not {self.compression!r}')
        set_(self, 'qos_overrides', dict(self.qos_overrides or {}))
        check_split_size(self.max_bag_size)
        set_(self, 'max_bag_duration', check_split_duration(self.max_bag_duration))
        if not (isinstance(self.chunk_size, int) and 0 < self.chunk_size <= MAX_CHUNK_SIZE):
            raise ValueError(f'chunk_size must be in (0, {MAX_CHUNK_SIZE}], '
                             f'not {self.chunk_size}')
        set_(self, 'flush_interval', _finite('flush_interval', self.flush_interval))
        set_(self, 'discovery_period',
             _finite('discovery_period', self.discovery_period, positive=True))
        set_(self, 'clock_wait', _finite('clock_wait', self.clock_wait))
        for name in ('depth', 'batch'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f'{name} must be at least 1, not {value}')


def _names(what: str, names: Sequence[str] | Collection[str]) -> list[str]:
    if isinstance(names, str):
        raise ValueError(f'{what} must be a list of topic names, not the string {names!r}')
    out = list(names)
    bad = [n for n in out if not isinstance(n, str) or not n]
    if bad:
        raise ValueError(f'{what}: not topic names: {bad}')
    return out

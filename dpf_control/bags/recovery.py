"""Recovering a bag whose recorder died: every readable file kept, the damaged ones rebuilt.

A recorder killed with SIGKILL leaves its last MCAP file without summary and footer (its open
chunk lost, a chunk being written torn) and no ``metadata.yaml``; the files it had finished
before (a split bag) are complete. :func:`recover_bag` takes the bag file by file:

- a complete file (it reads to its footer, every chunk CRC good) is kept as it is;
- a damaged file (truncated, a chunk whose CRC fails, no footer) is rebuilt under its own name
  from its complete chunks, chunk for chunk with the same compression, and the original is kept
  as ``NAME.mcap.damaged``; everything after a torn or unreadable record is lost, a chunk whose
  CRC fails is left out;
- a file with nothing readable (empty, or not MCAP) is left out of the bag (kept as
  ``.damaged``; an empty one removed);

and writes ``metadata.yaml`` listing the files kept, their counts and the topics (definitions,
hashes and QoS from the files' own channels); ``custom_data`` of an existing ``metadata.yaml``
is kept. The split and the compression of the recording stay as they were, and a killed split
recording loses at most its last open chunk.

With ``output`` the input is left untouched and the recovered bag written there (files
``OUT.mcap``, or ``OUT_<i>.mcap`` for a split bag).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from dpf_control.bags.bag_qos import qos_from_dicts
from dpf_control.bags.errors import BagError
from dpf_control.bags.mcap_writer import COMPRESSIONS, McapError, McapFileWriter
from dpf_control.bags.metadata import (
    MCAP_MAGIC,
    listed_files,
    read_metadata,
    split_index,
)
from dpf_control.bags.typestore import rosbags_version, schema_hash
from dpf_control.bags.writer import FileStats, TopicRecord, file_metadata, write_metadata

__all__ = ['FileRecovery', 'RecoverResult', 'recover_bag']


class FileRecovery(NamedTuple):
    """What :func:`recover_bag` did with one file."""

    name: str
    """The file's name in the bag (kept, rebuilt) or the original's (left out)."""
    state: str
    """``intact`` (kept as it was), ``rebuilt`` or ``left out`` (nothing readable)."""
    message_count: int
    truncated: bool = False
    """It ended inside a record (the usual SIGKILL case)."""
    skipped_chunks: int = 0
    """Damaged chunks (CRC mismatch, bad compression) left out."""


class RecoverResult(NamedTuple):
    """What :func:`recover_bag` did."""

    path: Path
    """The usable bag: the input directory, or the output directory if one was given."""
    rebuilt: bool
    """False when the bag was intact and left alone."""
    message_counts: dict[str, int]
    """Messages in the usable bag per topic."""
    files: tuple[FileRecovery, ...] = ()
    """Every file of the input, in order."""
    backups: tuple[Path, ...] = ()
    """Where the damaged originals were kept after an in-place recovery."""

    @property
    def message_count(self) -> int:
        """Messages in the usable bag in total."""
        return sum(self.message_counts.values())

    @property
    def truncated(self) -> bool:
        """A file ended inside a record."""
        return any(f.truncated for f in self.files)

    @property
    def skipped_chunks(self) -> int:
        """Damaged chunks left out, over all files."""
        return sum(f.skipped_chunks for f in self.files)


@dataclass
class _Summary:
    """A usable file: its stats and its channels (topic -> type, metadata, message count)."""

    stats: FileStats
    compression: str = ''
    channels: dict[str, tuple[str, str, Mapping[str, str], int]] = field(default_factory=dict)
    """topic -> (type, definition, channel metadata, messages in the file)."""


def _intact_summary(file: Path) -> _Summary | None:
    """The summary of a complete file (reads to its footer, every chunk CRC good), else None."""
    from mcap.reader import make_reader
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    try:
        with file.open('rb') as stream:
            records = StreamReader(stream, validate_crcs=True,
                                   record_size_limit=max(file.stat().st_size, 1)).records
            if not any(isinstance(record, Footer) for record in records):
                return None
            stream.seek(0)
            summary = make_reader(stream).get_summary()
    except Exception:  # any damage means: not intact
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    out = _Summary(FileStats(file.name, stats.message_start_time if stats.message_count else 0,
                             stats.message_end_time if stats.message_count else 0,
                             stats.message_count),
                   next((c.compression for c in summary.chunk_indexes), ''))
    for cid, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        if schema is None:
            continue
        out.channels[channel.topic] = (schema.name, schema.data.decode(errors='replace'),
                                       channel.metadata,
                                       stats.channel_message_counts.get(cid, 0))
    return out


class _Rebuild:
    """Copies the complete records of a damaged MCAP file into a new one, chunk for chunk."""

    def __init__(self, source: Path, target: Path) -> None:
        self.source = source
        self.target = target
        self.writer: McapFileWriter | None = None
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, int] = {}  # source channel id -> target channel id
        self.topics: dict[int, tuple[str, str, str, Mapping[str, str]]] = {}
        self.counts: dict[str, int] = {}
        self.truncated = False
        self.skipped = 0
        self.reason = 'no complete schema, channel or message'
        """Why nothing was readable, when nothing was."""

    def _writer(self, compression: str) -> McapFileWriter:
        if self.writer is None:
            self.writer = McapFileWriter(
                self.target, compression=compression if compression in COMPRESSIONS else 'zstd',
                chunk_size=2**62, library=f'dpf_control, rosbags {rosbags_version()}')
        return self.writer

    def _take(self, record: object, compression: str) -> None:
        from mcap.records import Channel, Message, Schema

        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            schema = self.schemas.get(record.schema_id)
            if schema is None or record.id in self.channels:
                return
            try:
                text = schema.data.decode()
                qos_from_dicts(record.metadata.get('offered_qos_profiles', ''))
                metadata = dict(record.metadata)
                if not metadata.get('topic_type_hash'):
                    metadata['topic_type_hash'] = schema_hash(schema.name, schema.encoding, text)
            except Exception:  # a damaged schema or channel: its messages are dropped
                return
            writer = self._writer(compression)
            sid = writer.add_schema(schema.name, schema.encoding, schema.data)
            self.channels[record.id] = writer.add_channel(
                record.topic, sid, message_encoding=record.message_encoding, metadata=metadata)
            self.topics[record.id] = (record.topic, schema.name, text, metadata)
            self.counts.setdefault(record.topic, 0)
        elif isinstance(record, Message):
            cid = self.channels.get(record.channel_id)
            if cid is not None:
                self._writer(compression).write_many(((cid, record.log_time, record.data),))
                self.counts[self.topics[record.channel_id][0]] += 1

    def run(self, fallback_compression: str) -> _Summary | None:
        """Copy; the new file's summary, or None if nothing was readable (no file written).

        Raises:
            McapError: The new file cannot be written.
        """
        from mcap.records import Chunk, Footer
        from mcap.stream_reader import StreamReader, breakup_chunk

        with self.source.open('rb') as stream:
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                self.reason = ('an empty file' if not self.source.stat().st_size
                               else 'not an MCAP file')
                return None
            records = StreamReader(stream, skip_magic=True, emit_chunks=True,
                                   record_size_limit=max(self.source.stat().st_size, 1)).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except Exception:  # a torn record: EndOfFile, struct.error, a bad string...
                    self.truncated = True
                    break
                if isinstance(record, Chunk):
                    try:
                        inner = list(breakup_chunk(record, validate_crc=True))
                    except Exception:  # a damaged chunk: CRC mismatch, bad compression, ...
                        self.skipped += 1
                        continue
                    for item in inner:
                        self._take(item, record.compression)
                    if self.writer is not None:
                        self.writer.close_chunk()
                elif isinstance(record, Footer):
                    break
                else:
                    self._take(record, fallback_compression)
        writer = self.writer
        if writer is None:
            return None
        count = writer.message_count
        writer.close(file_metadata(self.target.name, count))
        out = _Summary(FileStats(self.target.name, writer.start_time if count else 0,
                                 writer.end_time if count else 0, count), writer.compression)
        for topic, msgtype, text, metadata in self.topics.values():
            out.channels[topic] = (msgtype, text, metadata, self.counts[topic])
        return out


def _bag_is_intact(path: Path, files: list[Path],
                   summaries: Mapping[Path, _Summary | None]) -> bool:
    """metadata.yaml lists exactly the files, each complete, and counts what they hold."""
    if listed_files(path) != files or any(summaries[f] is None for f in files):
        return False
    try:
        meta = read_metadata(path)
    except BagError:
        return False
    held = sum(s.stats.message_count for s in summaries.values() if s is not None)
    return meta.get('message_count') == held


def _file_names(path: Path, target: Path, sources: list[Path]) -> dict[Path, str]:
    """The names of the recovered files: their own in place, ``OUT[_<i>].mcap`` in ``OUT``."""
    if target == path:
        return {s: s.name for s in sources}
    if len(sources) == 1 and split_index(sources[0])[0] < 0:
        return {sources[0]: f'{target.name}.mcap'}
    return {s: f'{target.name}_{i}.mcap' for i, s in enumerate(sources)}


def recover_bag(
    bag_dir: str | os.PathLike[str], *, output: str | os.PathLike[str] | None = None
) -> RecoverResult:
    """Make a bag usable after its recorder died (see the module docstring).

    An intact bag (``metadata.yaml`` listing its files, each complete, its count right) is left
    alone unless ``output`` is given.

    Args:
        bag_dir: The bag directory.
        output: Write the recovered bag to this new directory and leave ``bag_dir`` untouched.

    Raises:
        BagError: Not a directory, no ``.mcap`` in it, or nothing readable in any file.
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory')
    sources = sorted(path.glob('*.mcap'), key=split_index)
    if not sources:
        raise BagError(f'{path}: no .mcap file in the directory')
    summaries = {s: _intact_summary(s) for s in sources}
    intact = [s for s in summaries.values() if s is not None]
    if output is None and _bag_is_intact(path, sources, summaries):
        files = tuple(FileRecovery(s.stats.path, 'intact', s.stats.message_count) for s in intact)
        return RecoverResult(path, False, _counts(intact), files)
    try:
        custom = read_metadata(path).get('custom_data') or {}
    except BagError:
        custom = {}

    target = Path(output) if output is not None else path
    work = (target if output is not None
            else path.parent / f'.{path.name}.recover')
    if output is None and work.exists():
        shutil.rmtree(work)
    try:
        work.mkdir(parents=output is not None)
    except FileExistsError:
        raise BagError(f'{work} exists; recover writes a new bag directory') from None
    names = _file_names(path, target, sources)
    compression = next((s.compression for s in intact if s.compression), '')
    kept: list[tuple[Path, _Summary]] = []
    why: list[str] = []
    report: list[FileRecovery] = []
    rebuilt: list[Path] = []
    dropped: list[Path] = []
    try:
        for source in sources:
            summary = summaries[source]
            if summary is not None:
                if output is not None:
                    shutil.copyfile(source, work / names[source])
                    summary.stats = summary.stats._replace(path=names[source])
                kept.append((source, summary))
                report.append(FileRecovery(summary.stats.path, 'intact',
                                           summary.stats.message_count))
                continue
            rebuild = _Rebuild(source, work / names[source])
            try:
                summary = rebuild.run(compression)
            except McapError as err:
                raise BagError(f'cannot recover {source}: {err}') from err
            if summary is None:
                why.append(f'{source.name}: {rebuild.reason}')
                dropped.append(source)
                report.append(FileRecovery(source.name, 'left out', 0, rebuild.truncated,
                                           rebuild.skipped))
                continue
            rebuilt.append(source)
            kept.append((source, summary))
            report.append(FileRecovery(summary.stats.path, 'rebuilt',
                                       summary.stats.message_count, rebuild.truncated,
                                       rebuild.skipped))
        if not any(s.channels for _, s in kept):
            raise BagError(f'{path}: nothing to recover ({"; ".join(why)})')
        topics, counts = _topics([s for _, s in kept])
        write_metadata(work, topics, counts, [s.stats for _, s in kept], custom)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise

    backups: list[Path] = []
    if output is None:  # in place: the damaged originals set aside, the rebuilt moved in
        for source in rebuilt + dropped:
            if source.stat().st_size == 0:
                source.unlink()
                continue
            backup = source.with_name(source.name + '.damaged')
            source.replace(backup)
            backups.append(backup)
        for item in work.iterdir():
            item.replace(path / item.name)
        shutil.rmtree(work)
    return RecoverResult(target, True, counts, tuple(report), tuple(backups))


def _counts(summaries: Iterable[_Summary]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for summary in summaries:
        for topic, (_t, _d, _m, n) in summary.channels.items():
            counts[topic] = counts.get(topic, 0) + n
    return counts


def _topics(summaries: list[_Summary]) -> tuple[list[TopicRecord], dict[str, int]]:
    """The topics of the kept files (first definition met) and their message counts."""
    topics: dict[str, TopicRecord] = {}
    for summary in summaries:
        for topic, (msgtype, text, metadata, _n) in summary.channels.items():
            if topic in topics:
                continue
            try:
                qos = qos_from_dicts(metadata.get('offered_qos_profiles', ''))
            except BagError:
                qos = ()
            topics[topic] = TopicRecord(topic, msgtype, text,
                                        metadata.get('topic_type_hash', ''), qos)
    return list(topics.values()), _counts(summaries)


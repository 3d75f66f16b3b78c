"""Recovering a bag whose recorder died: summary, index and ``metadata.yaml`` rebuilt.

A recorder killed with SIGKILL leaves MCAP files without their summary and footer and no
``metadata.yaml``; :func:`recover_bag` reads what is complete in them and makes a bag that every
reader opens again.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from dpf_control.bags.bag_qos import qos_from_dicts
from dpf_control.bags.errors import BagError
from dpf_control.bags.metadata import MCAP_MAGIC, listed_files, mcap_files
from dpf_control.bags.reader import bag_info
from dpf_control.bags.typestore import schema_hash
from dpf_control.bags.writer import BagRecorder

__all__ = ['RecoverResult', 'recover_bag']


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



def _bag_is_intact(bag_dir: Path, files: Sequence[Path]) -> bool:
    """metadata.yaml lists the files and each MCAP reads to its footer, every chunk CRC good."""
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    if listed_files(bag_dir) != list(files):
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
                    rihs01 = schema_hash(schema.name, schema.encoding, text)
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
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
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


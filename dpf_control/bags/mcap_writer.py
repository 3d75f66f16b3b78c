"""An MCAP file writer on the public MCAP format (https://mcap.dev/spec), chunked and indexed.

The records, in file order::

    magic, Header (profile "ros2"),
    per chunk: Chunk (0x06; Schema, Channel and Message records, compressed with zstd or lz4
               or not at all, CRC32 of the uncompressed records), one Message Index (0x07)
               per channel in it,
    Metadata "rosbag2" (0x0C, optional), Data End (0x0F, CRC32 of the data section),
    summary: Schemas, Channels, Chunk Indexes (0x08), Metadata Index (0x0D), Statistics
             (0x0B), Summary Offsets (0x0E),
    Footer (0x02), magic.

Schemas and channels are written into the chunk that holds their first message, as rosbag2
and rosbags do, so a reader streaming a truncated file meets them before their messages; the
summary repeats them for readers that seek (rosbags, ``mcap``, Foxglove).

Crash safety: the header is flushed when the file is created, and every closed chunk is written
and flushed to the file with its message indexes; a process killed mid-recording loses only the
open chunk (see ``dpf_control.bags.recovery.recover_bag``).

Why hand-written: rosbags' writer offers no chunk size, no flush per chunk and no lz4, and
changing them means overriding its private state; ``mcap``'s writer needs a record object per
message. This writer packs each Message record with one ``struct`` call into the open chunk
and keeps the message index as a flat ``array('Q')``; ``make bench`` rows ``ros.mcap_write*``
compare it with rosbags' ``Writer`` in the same run.
"""

from __future__ import annotations

import contextlib
import os
import struct
import sys
import zlib
from array import array
from collections.abc import Callable, Iterable, Mapping
from io import BytesIO
from pathlib import Path
from typing import BinaryIO

__all__ = ['COMPRESSIONS', 'MAGIC', 'McapError', 'McapFileWriter']

MAGIC = b'\x89MCAP0\r\n'
COMPRESSIONS = ('', 'zstd', 'lz4')
"""Chunk compressions: none, zstd, lz4 (frame format), the names the MCAP spec uses."""

ZSTD_LEVEL = 1
"""zstd level of chunk compression (rosbag2's ``zstd_fast`` preset compresses as fast)."""

_MESSAGE = struct.Struct('<BQHIQQ')
"""Message record: opcode, record length, channel id, sequence, log time, publish time."""
_CHUNK_HEAD = struct.Struct('<BQQQQI')
"""Chunk record up to the compression name: opcode, length, start, end, size, CRC."""
_INDEX_HEAD = struct.Struct('<BQHI')
"""Message Index record: opcode, length, channel id, byte length of the entries."""
_RECORD_HEAD = struct.Struct('<BQ')
_NO_TIME = 2**64 - 1


class McapError(Exception):
    """The MCAP file cannot be created or written."""


def _string(text: str) -> bytes:
    raw = text.encode()
    return struct.pack('<I', len(raw)) + raw


def _map(items: Mapping[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in sorted(items.items()))
    return struct.pack('<I', len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD_HEAD.pack(opcode, len(body)) + body


def _compressor(compression: str) -> Callable[[bytes | memoryview], bytes] | None:
    if compression == 'zstd':
        import zstandard

        return zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress
    if compression == 'lz4':
        import lz4.frame

        return lz4.frame.compress
    return None


class _Chunk:
    """The open chunk: its records, time range and message index per channel."""

    __slots__ = ('bio', 'end', 'index', 'start')

    def __init__(self) -> None:
        self.bio = BytesIO()
        self.start = _NO_TIME
        self.end = 0
        self.index: dict[int, array] = {}


class McapFileWriter:
    """Writes one MCAP file; not thread-safe.

    Args:
        path: The file to create (must not exist).
        compression: ``''``, ``'zstd'`` or ``'lz4'`` (see :data:`COMPRESSIONS`).
        chunk_size: Close the open chunk when its records reach this many bytes.
        library: The Header's library string.

    Raises:
        McapError: The file exists or cannot be created, or a bad compression.
    """

    def __init__(self, path: str | os.PathLike[str], *, compression: str = '',
                 chunk_size: int = 256 * 1024, library: str = 'dpf_control') -> None:
        if compression not in COMPRESSIONS:
            raise McapError(f'compression must be one of {COMPRESSIONS}, not {compression!r}')
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = chunk_size
        self._compress = _compressor(compression)
        try:
            self._file: BinaryIO = self.path.open('xb')
        except OSError as err:
            raise McapError(f'cannot create {self.path}: {err.strerror or err}') from err
        self._pos = 0
        self._crc = 0
        self._schemas: list[bytes] = []       # Schema record bodies, id = index + 1
        self._channels: dict[int, bytes] = {}  # Channel record bodies by id
        self._pending: list[bytes] = []        # schema/channel records for the next chunk
        self._chunk_indexes: list[bytes] = []
        self.counts: dict[int, int] = {}
        """Messages written per channel id."""
        self.start_time = _NO_TIME
        self.end_time = 0
        self._chunk = _Chunk()
        self._closed = False
        self._write(MAGIC + _record(0x01, _string('ros2') + _string(library)))
        self._flush()  # on disk at once: a file killed before its first chunk is still MCAP

    def _flush(self) -> None:
        try:
            self._file.flush()
        except OSError as err:
            raise McapError(f'cannot write {self.path}: {err.strerror or err}') from err

    # --- low level ------------------------------------------------------------------------

    def _write(self, data: bytes | memoryview) -> None:
        try:
            self._file.write(data)
        except OSError as err:
            raise McapError(f'cannot write {self.path}: {err.strerror or err}') from err
        self._pos += len(data)
        self._crc = zlib.crc32(data, self._crc)

    @property
    def size(self) -> int:
        """Bytes written to the file so far plus the open chunk's records."""
        return self._pos + self._chunk.bio.tell()

    @property
    def message_count(self) -> int:
        """Messages written in total."""
        return sum(self.counts.values())

    # --- schemas, channels, messages --------------------------------------------------------

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema (``ros2msg`` text as bytes); its id (from 1)."""
        sid = len(self._schemas) + 1
        body = struct.pack('<H', sid) + _string(name) + _string(encoding)
        body += struct.pack('<I', len(data)) + data
        self._schemas.append(body)
        self._pending.append(_record(0x03, body))
        return sid

    def add_channel(self, topic: str, schema_id: int, *, message_encoding: str = 'cdr',
                    metadata: Mapping[str, str] | None = None) -> int:
        """Register a channel of ``schema_id``; its id (from 1)."""
        cid = len(self._channels) + 1
        body = (struct.pack('<HH', cid, schema_id) + _string(topic) + _string(message_encoding)
                + _map(metadata or {}))
        self._channels[cid] = body
        self.counts[cid] = 0
        self._pending.append(_record(0x04, body))
        return cid

    def write_many(self, messages: Iterable[tuple[int, int, bytes | memoryview]]) -> None:
        """Append Message records ``(channel id, log time ns, data)`` to the open chunk,
        closing it whenever it reaches ``chunk_size``.

        Raises:
            McapError: Writing a full chunk failed (the file is then unusable: abort it).
        """
        pack, limit = _MESSAGE.pack, self.chunk_size
        counts = self.counts
        chunk = self._chunk
        if self._pending:
            self._flush_pending(chunk)
        bio, index = chunk.bio, chunk.index
        lo, hi = chunk.start, chunk.end
        for cid, t, data in messages:
            if t < lo:
                lo = t
            if t > hi:
                hi = t
            counts[cid] += 1
            entries = index.get(cid)
            if entries is None:
                entries = index[cid] = array('Q')
            entries.append(t)
            entries.append(bio.tell())
            bio.write(pack(0x05, 22 + len(data), cid, 0, t, t))
            bio.write(data)
            if bio.tell() >= limit:
                chunk.start, chunk.end = lo, hi
                self.close_chunk()
                chunk = self._chunk
                bio, index = chunk.bio, chunk.index
                lo, hi = chunk.start, chunk.end
        chunk.start, chunk.end = lo, hi

    def _flush_pending(self, chunk: _Chunk) -> None:
        for rec in self._pending:
            chunk.bio.write(rec)
        self._pending.clear()

    def close_chunk(self) -> None:
        """Write the open chunk (if it holds messages) and its message indexes; flush."""
        chunk = self._chunk
        if not chunk.index:
            return
        records = chunk.bio.getbuffer()
        size = len(records)
        crc = zlib.crc32(records)
        data = self._compress(records) if self._compress is not None else records
        name = _string(self.compression)
        chunk_start = self._pos
        length = 8 * 3 + 4 + len(name) + 8 + len(data)
        self._write(_CHUNK_HEAD.pack(0x06, length, chunk.start, chunk.end, size, crc) + name
                    + struct.pack('<Q', len(data)))
        self._write(data)
        compressed_size = len(data)
        del data
        records.release()
        chunk_end = self._pos
        offsets = []
        for cid, entries in chunk.index.items():
            offsets.append(struct.pack('<HQ', cid, self._pos))
            if sys.byteorder != 'little':
                entries.byteswap()
            raw = entries.tobytes()
            self._write(_INDEX_HEAD.pack(0x07, 6 + len(raw), cid, len(raw)) + raw)
        index_offsets = b''.join(offsets)
        self._chunk_indexes.append(
            struct.pack('<QQQQ', chunk.start, chunk.end, chunk_start, chunk_end - chunk_start)
            + struct.pack('<I', len(index_offsets)) + index_offsets
            + struct.pack('<Q', self._pos - chunk_end) + name
            + struct.pack('<QQ', compressed_size, size))
        self.start_time = min(self.start_time, chunk.start)
        self.end_time = max(self.end_time, chunk.end)
        self._chunk = _Chunk()
        self._flush()

    # --- end --------------------------------------------------------------------------------

    def close(self, metadata: Mapping[str, Mapping[str, str]] | None = None) -> None:
        """Write the open chunk, ``metadata`` records, Data End, the summary and the footer."""
        if self._closed:
            return
        self.close_chunk()
        meta_index = []
        for name, values in (metadata or {}).items():
            start = self._pos
            self._write(_record(0x0C, _string(name) + _map(values)))
            meta_index.append(struct.pack('<QQ', start, self._pos - start) + _string(name))
        self._write(_record(0x0F, struct.pack('<I', self._crc)))

        summary_start = self._pos
        summary = BytesIO()
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, bodies: Iterable[bytes]) -> None:
            begin = summary.tell()
            for body in bodies:
                summary.write(_record(opcode, body))
            if summary.tell() > begin:
                groups.append((opcode, summary_start + begin, summary.tell() - begin))

        group(0x03, self._schemas)
        group(0x04, self._channels.values())
        group(0x08, self._chunk_indexes)
        group(0x0D, meta_index)
        counts = b''.join(struct.pack('<HQ', cid, n) for cid, n in sorted(self.counts.items()))
        start = self.start_time if self.message_count else 0
        group(0x0B, [struct.pack('<QHIIIIQQI', self.message_count, len(self._schemas),
                                 len(self._channels), 0, len(meta_index),
                                 len(self._chunk_indexes), start, self.end_time, len(counts))
                     + counts])
        offsets_start = summary_start + summary.tell()
        for opcode, begin, length in groups:
            summary.write(_record(0x0E, struct.pack('<BQQ', opcode, begin, length)))
        body = summary.getvalue()
        footer = _RECORD_HEAD.pack(0x02, 20) + struct.pack('<QQ', summary_start, offsets_start)
        crc = zlib.crc32(footer, zlib.crc32(body))
        self._write(body + footer + struct.pack('<I', crc) + MAGIC)
        self._closed = True
        try:
            self._file.close()
        except OSError as err:
            raise McapError(f'cannot close {self.path}: {err.strerror or err}') from err

    def abort(self) -> None:
        """Close the file without a summary (a reader must recover it); never raises."""
        self._closed = True
        with contextlib.suppress(OSError):
            self._file.close()

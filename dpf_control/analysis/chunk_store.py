"""A study's results on disk as they finish: one Parquet file per chunk, so that an interrupted
study keeps what finished and resumes without redoing it.

A store is a folder (``dpf_sweep``'s ``OUT/sweep.parts``, ``dpf_compare``'s
``OUT/results.parts``)::

    manifest.json       {"format": 1, "what": "dpf_sweep", "job": "<sha256>",
                         "chunks": ["runs-0-500", ...], "info": {...}}
    runs-0-500.parquet  the rows of one finished chunk

``job`` is a digest of everything the results depend on (:func:`digest` of the study's inputs),
so a store is resumed only by the same study (:class:`StoreError` otherwise); ``info`` holds
what the study needs to cut the same chunks again (their bounds). A chunk file is written under
a temporary name and renamed, so a file with a chunk's name is complete: a chunk interrupted
while being written is simply not there.

Rows are columns (a mapping of names to arrays, as a sweep's) or a list of row mappings (as the
benchmark's); each is read back in the form it was written with its types (float64, int64,
bool, str): a resumed study's table is the uninterrupted one's, value for value.

Parquet files are read by pyarrow, pandas, polars and DuckDB
(``duckdb -c "select * from 'OUT/sweep.parts/*.parquet'"``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['ChunkStore', 'StoreError', 'digest']

FORMAT = 1
MANIFEST = 'manifest.json'
SUFFIX = '.parquet'
KEY = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,127}')
_FORM = b'dpf.form'


class StoreError(ValueError):
    """A store that cannot be started or resumed (it exists, it is another study's, ...)."""


def digest(*inputs: Any) -> str:
    """SHA-256 of the pickled ``inputs``: equal for equal inputs built the same way."""
    return hashlib.sha256(pickle.dumps(inputs, protocol=5)).hexdigest()


class ChunkStore:
    """The chunk files of one study in ``folder`` (see the module docstring)."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)
        self.manifest: dict[str, Any] | None = None

    def exists(self) -> bool:
        """Whether ``folder`` holds a study (its manifest)."""
        return (self.folder / MANIFEST).is_file()

    def start(self, what: str, job: str, keys: Sequence[str],
              info: Mapping[str, Any] | None = None) -> None:
        """Begin a new study; :class:`StoreError` when the folder holds one already."""
        if self.exists():
            raise StoreError(f'{self.folder} holds an interrupted study already')
        for key in keys:
            if KEY.fullmatch(key) is None:
                raise StoreError(f'{key!r} is not a chunk key (letters, digits, _ . -)')
        if len(set(keys)) != len(keys):
            raise StoreError('chunk keys must be distinct')
        self.folder.mkdir(parents=True, exist_ok=True)
        manifest = {'format': FORMAT, 'what': what, 'job': job, 'chunks': list(keys),
                    'info': dict(info or {})}
        temporary = self.folder / f'{MANIFEST}.tmp'
        temporary.write_text(json.dumps(manifest, indent=1) + '\n', encoding='utf-8')
        os.replace(temporary, self.folder / MANIFEST)
        self.manifest = manifest

    def resume(self, what: str, job: str) -> dict[str, Any]:
        """Take up the study in the folder; its ``info``. :class:`StoreError` when there is
        none or it is another study (other inputs: other parameters, runs, cases, or another
        version of the package)."""
        try:
            manifest = json.loads((self.folder / MANIFEST).read_text(encoding='utf-8'))
        except FileNotFoundError:
            raise StoreError(f'{self.folder} holds no interrupted study') from None
        except (OSError, ValueError) as err:
            raise StoreError(f'{self.folder / MANIFEST} cannot be read: {err}') from err
        if not isinstance(manifest, dict) or manifest.get('format') != FORMAT:
            raise StoreError(f'{self.folder / MANIFEST} is not a manifest of this version')
        if manifest.get('what') != what or manifest.get('job') != job:
            raise StoreError(f'{self.folder} holds another study ({manifest.get("what")}: '
                             'other inputs, or another version of the package)')
        self.manifest = manifest
        return dict(manifest.get('info') or {})

    @property
    def keys(self) -> list[str]:
        return list(self.manifest['chunks']) if self.manifest else []

    def _file(self, key: str) -> Path:
        if KEY.fullmatch(key) is None:
            raise StoreError(f'{key!r} is not a chunk key')
        return self.folder / f'{key}{SUFFIX}'

    def has(self, key: str) -> bool:
        return self._file(key).is_file()

    def finished(self) -> list[str]:
        """Keys of the finished chunks, in manifest order."""
        return [key for key in self.keys if self.has(key)]

    def write(self, key: str, rows: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> None:
        """Store one chunk's rows (columns, or a list of row mappings)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if isinstance(rows, Mapping):
            table = pa.table({name: np.asarray(values) for name, values in rows.items()})
            form = b'columns'
        else:
            table = pa.Table.from_pylist([dict(row) for row in rows])
            form = b'rows'
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), _FORM: form})
        final = self._file(key)
        temporary = final.with_name(f'{final.name}.tmp')
        pq.write_table(table, temporary)
        os.replace(temporary, final)

    def read(self, key: str) -> dict[str, np.ndarray] | list[dict[str, Any]]:
        """One chunk's rows, in the form they were written."""
        import pyarrow.parquet as pq

        table = pq.read_table(self._file(key))
        if (table.schema.metadata or {}).get(_FORM) == b'rows':
            return table.to_pylist()
        out = {}
        for name in table.column_names:
            values = table.column(name).to_numpy(zero_copy_only=False)
            out[name] = np.asarray(values.tolist()) if values.dtype == object else values
        return out

    def runs(self, key: str) -> int:
        """Rows in a finished chunk (read from its footer)."""
        import pyarrow.parquet as pq

        return int(pq.read_metadata(self._file(key)).num_rows)

    def remove(self) -> None:
        """Delete the store's own files (manifest, chunks, temporaries) and, if then empty,
        the folder: nothing else in it is touched."""
        if not self.folder.is_dir():
            return
        for entry in self.folder.iterdir():
            if entry.is_file() and (entry.name in (MANIFEST, f'{MANIFEST}.tmp')
                                    or entry.name.endswith((SUFFIX, f'{SUFFIX}.tmp'))):
                entry.unlink()
        with contextlib.suppress(OSError):     # something else is in it: keep it
            self.folder.rmdir()

"""Files given by a user (path, scenario, controller and QoS files): bounded, UTF-8, YAML without
a key given twice.

:func:`read_text` reads at most ``limit + 1`` bytes, so an endless file (``/dev/zero``, a pipe)
or a huge one is refused at once instead of growing the reader to gigabytes; :func:`load_yaml`
refuses a mapping key given twice, which YAML loaders otherwise resolve by silently keeping the
last one (``a: {mode: stanley}`` then ``a: {mode: rpp}``). Both raise :class:`InputFileError`
(a ``ValueError``) with one line naming the file; a file that cannot be opened at all is the
caller's ``OSError``.

>>> load_yaml('a: 1\\na: 2\\n', 'c.yaml')
Traceback (most recent call last):
...
dpf_control.core.inputs.InputFileError: c.yaml: key 'a' given twice (line 2)
"""

from __future__ import annotations

import os
from typing import Any

import yaml

__all__ = ['InputFileError', 'load_yaml', 'read_text', 'size_text']


class InputFileError(ValueError):
    """A file that is readable but not acceptable: too large, not UTF-8, not valid YAML."""


def size_text(limit: int) -> str:
    """``50 MiB``, ``1 MiB``, ``6 bytes``."""
    if limit >= 1 << 20 and limit % (1 << 20) == 0:
        return f'{limit >> 20} MiB'
    return f'{limit} bytes'


def read_text(path: str | os.PathLike[str], *, limit: int, what: str) -> str:
    """The UTF-8 text of the file ``path``, at most ``limit`` bytes of it.

    Raises:
        OSError: The file cannot be opened or read.
        InputFileError: It is larger than ``limit`` (``PATH: larger than 1 MiB: not a
            <what>``) or not UTF-8.
    """
    name = os.fspath(path)
    with open(name, 'rb') as f:
        raw = f.read(limit + 1)
    if len(raw) > limit:
        raise InputFileError(f'{name}: larger than {size_text(limit)}: not a {what}')
    try:
        return raw.decode('utf-8')
    except UnicodeDecodeError as err:
        raise InputFileError(f'{name}: not a text file (not UTF-8 at byte {err.start}): not '
                             f'a {what}') from err


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping key given twice."""


def _mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    """A mapping whose own keys are distinct (keys merged in with ``<<: *anchor`` may be
    overridden: that is what the merge is for)."""
    seen: set[Any] = set()
    for key_node, _ in node.value:
        if key_node.tag == 'tag:yaml.org,2002:merge':
            continue
        key = loader.construct_object(key_node, deep=deep)
        try:
            repeated = key in seen
        except TypeError:        # an unhashable key: the constructor reports it
            continue
        if repeated:
            raise yaml.constructor.ConstructorError(
                None, None, f'key {key!r} given twice (line {key_node.start_mark.line + 1})',
                key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def load_yaml(text: str, origin: str = '') -> Any:
    """The data of a YAML document (safe types only); :class:`InputFileError` (naming
    ``origin``, the file, if given) when it is not valid YAML or gives a mapping key twice."""
    where = f'{origin}: ' if origin else ''
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader: safe types only
    except yaml.constructor.ConstructorError as err:
        if err.problem and 'given twice' in err.problem:
            raise InputFileError(f'{where}{err.problem}') from err
        raise InputFileError(f'{where}not valid YAML: {_problem(err)}') from err
    except yaml.YAMLError as err:
        raise InputFileError(f'{where}not valid YAML: {_problem(err)}') from err


def _problem(err: yaml.YAMLError) -> str:
    problem = getattr(err, 'problem', None) or str(err).splitlines()[0]
    mark = getattr(err, 'problem_mark', None)
    return problem + (f' (line {mark.line + 1}, column {mark.column + 1})' if mark else '')

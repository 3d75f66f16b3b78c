"""A short text form of line-and-arc paths for people, the same as YAML, and path files.

Text form (lengths in metres, angles in degrees)::

    start 0 0 0; line 5; arc 3 90; line 4; arc -2 90

Statements are separated by ``;`` or newlines; ``#`` starts a comment to the end of the line.

* ``start X Y HEADING_DEG``: the start pose; optional, only as the first statement
  (default ``start 0 0 0``).
* ``line LENGTH``: a straight segment, ``LENGTH > 0``.
* ``arc RADIUS ANGLE_DEG``: a circular arc of radius ``|RADIUS|`` turning through ``|ANGLE_DEG|``
  (nonzero; 360 or more is one or more laps: ``arc 3 720`` is two full circles). It turns left
  (counter-clockwise) when ``RADIUS`` and ``ANGLE_DEG`` have the same sign and right otherwise:
  ``arc 3 90`` and ``arc -3 -90`` are left turns, ``arc -3 90`` and ``arc 3 -90`` right turns.
  An arc of 360 degrees or more is built of equal arcs of at most 180 degrees, except one full
  circle that ends the path (:func:`~dpf_control.core.paths.path.circle`).

Limits (refused beyond, naming the statement): coordinates within
:data:`~dpf_control.core.paths.geometry.MAX_COORDINATE`, ``|RADIUS|`` within
[:data:`~dpf_control.core.paths.geometry.MIN_RADIUS`,
:data:`~dpf_control.core.paths.geometry.MAX_RADIUS`], lengths
and the whole path at most :data:`~dpf_control.core.paths.path.MAX_PATH_LENGTH`, at most
:data:`~dpf_control.core.paths.path.MAX_SEGMENTS` segments.
* ``turn ANGLE_DEG``: a corner, turning the heading in place (``+`` = left,
  ``|ANGLE_DEG| <= 180``); it must be followed by a ``line`` or ``arc``.

Each segment starts where the previous one ends, with its end heading (plus any ``turn``). The
example ends at ``(10, 9)`` with heading 0: ``line 5`` to ``(5, 0)``; the left arc about
``(5, 3)`` to ``(8, 3)``, heading 90; ``line 4`` to ``(8, 7)``; the right arc about ``(10, 7)``
to ``(10, 9)``, heading 0.

YAML form, the same path::

    start: [0, 0, 0]          # x, y, heading_deg (optional)
    segments:
      - line: 5               # or {length: 5}
      - arc: {radius: 3, angle: 90}   # or [3, 90]
      - turn: 0               # a corner
      - line: 4
      - arc: {radius: -2, angle: 90}

or a list of sparse poses, read by :func:`~dpf_control.core.paths.path.from_poses`::

    poses: [[0, 0, 0], [5, 0, 0], [8, 3, 90]]   # x, y, yaw_deg
    form: sparse              # optional: sparse (default), dense or auto
    fit_tolerance: 0.01       # optional, for the dense form

A YAML document that is a single string is read as the text form. :func:`path_to_spec` writes
the text form of any :class:`~dpf_control.core.paths.path.GeometricPath` (exact round trip, up to
rounding).
Errors are :class:`~dpf_control.core.errors.PathSpecError` naming the statement and the token.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any, NamedTuple

from dpf_control.core.errors import PathError, PathSpecError
from dpf_control.core.inputs import InputFileError, load_yaml, read_text
from dpf_control.core.paths.geometry import (
    MAX_COORDINATE,
    MAX_RADIUS,
    MIN_RADIUS,
    Arc,
    Line,
    Segment,
    wrap_angle,
)
from dpf_control.core.paths.path import (
    MAX_PATH_LENGTH,
    MAX_SEGMENTS,
    GeometricPath,
    circle,
    from_poses,
)

__all__ = [
    'circle',
    'load_path_file',
    'parse_spec_text',
    'parse_spec_yaml',
    'path_to_spec',
]

_USAGE = {
    'start': 'start X Y HEADING_DEG',
    'line': 'line LENGTH',
    'arc': 'arc RADIUS ANGLE_DEG',
    'turn': 'turn ANGLE_DEG',
}
_ARITY = {name: len(usage.split()) - 1 for name, usage in _USAGE.items()}
MAX_FILE_BYTES = 50 << 20
"""Largest path file read (bytes; 100,000 poses of CSV or YAML take a few MiB)."""
TURN_TOLERANCE = 1e-9
"""``path_to_spec`` writes a ``turn`` for heading breaks larger than this (rad)."""
LAP_PIECE_DEG = 180.0
"""An ``arc`` of 360 degrees or more (laps) is built as equal arcs of at most this angle."""


class _Command(NamedTuple):
    kind: str
    values: tuple[float, ...]
    statement: int
    label: str


def _fail(cmd: _Command, message: str, token: str | None = None) -> PathSpecError:
    return PathSpecError(f'{cmd.label}: {message}', statement=cmd.statement, token=token)


# --- text ---------------------------------------------------------------------------------------

def _statements(text: str) -> list[tuple[int, int, str]]:
    """``(statement number, line number, statement)`` for each non-empty statement."""
    out: list[tuple[int, int, str]] = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        for part in line.split('#', 1)[0].split(';'):
            statement = ' '.join(part.split())
            if statement:
                out.append((len(out) + 1, line_no, statement))
    return out


def _parse_number(token: str, label: str, index: int, usage: str) -> float:
    try:
        value = float(token)
    except ValueError as err:
        raise PathSpecError(f"{label}: '{token}' is not a number (expected '{usage}')",
                            statement=index, token=token) from err
    if not math.isfinite(value):
        raise PathSpecError(f"{label}: '{token}' is not a finite number (expected '{usage}')",
                            statement=index, token=token)
    return value


def _text_commands(text: str) -> list[_Command]:
    statements = _statements(text)
    multiline = len(text.strip().splitlines()) > 1
    commands = []
    for index, line_no, statement in statements:
        where = f'statement {index} (line {line_no})' if multiline else f'statement {index}'
        label = f"{where} '{statement}'"
        word, *tokens = statement.split()
        kind = word.lower()
        if kind not in _USAGE:
            raise PathSpecError(f"{label}: unknown command '{word}', expected one of "
                                + ', '.join(f"'{u}'" for u in _USAGE.values()),
                                statement=index, token=word)
        usage = _USAGE[kind]
        if len(tokens) != _ARITY[kind]:
            count = f"{len(tokens)} number{'' if len(tokens) == 1 else 's'}"
            extra = tokens[_ARITY[kind]] if len(tokens) > _ARITY[kind] else None
            raise PathSpecError(f"{label}: expected '{usage}', got {count}",
                                statement=index, token=extra)
        values = tuple(_parse_number(t, label, index, usage) for t in tokens)
        commands.append(_Command(kind, values, index, label))
    return commands


def parse_spec_text(text: str) -> GeometricPath:
    """The path described by the text form (see the module docstring)."""
    if not isinstance(text, str):
        raise PathSpecError(f'a path spec must be text, got {type(text).__name__}')
    return _build(_text_commands(text))


# --- YAML ---------------------------------------------------------------------------------------

def _yaml_number(value: Any, cmd_label: str, index: int, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PathSpecError(f'{cmd_label}: {what} must be a number, got {value!r}',
                            statement=index, token=str(value))
    number = float(value)
    if not math.isfinite(number):
        raise PathSpecError(f'{cmd_label}: {what} must be finite, got {value!r}',
                            statement=index, token=str(value))
    return number


def _yaml_segment(item: Any, index: int) -> _Command:
    label = f'segments item {index} ({item!r})'
    if isinstance(item, str):
        commands = _text_commands(item)
        if len(commands) != 1:
            raise PathSpecError(f'{label}: expected one statement, got {len(commands)}',
                                statement=index)
        cmd = commands[0]
        if cmd.kind == 'start':
            raise PathSpecError(f"{label}: 'start' belongs in the 'start' key",
                                statement=index, token='start')
        return cmd._replace(statement=index, label=label)
    if not isinstance(item, Mapping) or len(item) != 1:
        raise PathSpecError(f"{label}: expected a mapping with one key, 'line', 'arc' or "
                            "'turn' (e.g. {line: 5}, {arc: {radius: 3, angle: 90}})",
                            statement=index)
    (key, value), = item.items()
    kind = str(key).lower()
    names = {'line': ('length',), 'arc': ('radius', 'angle'), 'turn': ('angle',)}
    if kind not in names:
        raise PathSpecError(f"{label}: unknown segment '{key}', expected 'line', 'arc' or "
                            "'turn'", statement=index, token=str(key))
    fields = names[kind]
    if isinstance(value, Mapping):
        unknown = sorted(str(k) for k in value if k not in fields)
        missing = [f for f in fields if f not in value]
        if unknown or missing:
            raise PathSpecError(f'{label}: expected keys {list(fields)}'
                                + (f', unknown {unknown}' if unknown else '')
                                + (f', missing {missing}' if missing else ''),
                                statement=index, token=(unknown or missing)[0])
        raw = [value[f] for f in fields]
    elif isinstance(value, list | tuple):
        if len(value) != len(fields):
            raise PathSpecError(f'{label}: expected [{", ".join(f.upper() for f in fields)}]'
                                f', got {len(value)} values', statement=index)
        raw = list(value)
    elif len(fields) == 1:
        raw = [value]
    else:
        raise PathSpecError(f'{label}: expected {{radius: R, angle: DEG}} or [R, DEG]',
                            statement=index, token=str(value))
    values = tuple(_yaml_number(v, label, index, f) for v, f in zip(raw, fields, strict=True))
    return _Command(kind, values, index, label)


def parse_spec_yaml(text_or_mapping: str | Mapping[str, Any]) -> GeometricPath:
    """The path described by a YAML document (text) or its loaded mapping."""
    data: Any = text_or_mapping
    if isinstance(text_or_mapping, str):
        try:
            data = load_yaml(text_or_mapping)
        except InputFileError as err:
            raise PathSpecError(str(err).replace('not valid YAML', 'invalid YAML', 1)) from err
    if isinstance(data, str):
        return parse_spec_text(data)
    if not isinstance(data, Mapping):
        raise PathSpecError("a YAML path must be a mapping with 'segments' or 'poses', got "
                            f'{type(data).__name__}')
    known = {'start', 'segments', 'poses', 'form', 'fit_tolerance'}
    unknown = sorted(str(k) for k in data if k not in known)
    if unknown:
        raise PathSpecError(f'unknown key(s) {unknown} in a YAML path, expected '
                            f'{sorted(known)}', token=unknown[0])
    if 'poses' in data:
        return _yaml_poses(data)
    for key in ('form', 'fit_tolerance'):
        if key in data:
            raise PathSpecError(f"'{key}' only applies to 'poses'", token=key)
    if 'segments' not in data:
        raise PathSpecError("a YAML path needs 'segments' (or 'poses')")
    segments = data['segments']
    if not isinstance(segments, list):
        raise PathSpecError(f"'segments' must be a list, got {type(segments).__name__}")
    commands = []
    if 'start' in data:
        start = data['start']
        if not isinstance(start, list | tuple) or len(start) != 3:
            raise PathSpecError(f"'start' must be [x, y, heading_deg], got {start!r}",
                                token='start')
        label = f'start {start!r}'
        commands.append(_Command('start', tuple(
            _yaml_number(v, label, 0, f) for v, f in zip(start, ('x', 'y', 'heading_deg'),
                                                          strict=True)), 0, label))
    commands += [_yaml_segment(item, i) for i, item in enumerate(segments, start=1)]
    return _build(commands)


def _yaml_poses(data: Mapping[str, Any]) -> GeometricPath:
    if 'segments' in data or 'start' in data:
        raise PathSpecError("'poses' cannot be combined with 'start' or 'segments'",
                            token='poses')
    poses = data['poses']
    if not isinstance(poses, list):
        raise PathSpecError(f"'poses' must be a list of [x, y, yaw_deg], got {poses!r}")
    rows = []
    for i, pose in enumerate(poses):
        label = f'poses item {i} ({pose!r})'
        if not isinstance(pose, list | tuple) or len(pose) != 3:
            raise PathSpecError(f'{label}: expected [x, y, yaw_deg]', statement=i)
        x, y, yaw = (_yaml_number(v, label, i, f) for v, f in zip(pose, ('x', 'y', 'yaw_deg'),
                                                                  strict=True))
        rows.append((x, y, math.radians(yaw)))
    form = data.get('form', 'sparse')
    tolerance = data.get('fit_tolerance', 0.01)
    try:
        return from_poses(rows, form=form, fit_tolerance=tolerance)
    except PathError as err:
        raise PathSpecError(f'poses: {err}') from err


# --- building and writing -----------------------------------------------------------------------

def _arc_pieces(angle: float, last: bool) -> int:
    """How many equal arcs ``arc R ANGLE_DEG`` is built of: one below 360 degrees (and for a
    full circle that ends the path, :func:`~dpf_control.core.paths.path.circle`), else laps split
    into arcs of at most :data:`LAP_PIECE_DEG`."""
    if abs(angle) < 360.0 or (abs(angle) == 360.0 and last):
        return 1
    return math.ceil(abs(angle) / LAP_PIECE_DEG)


def _check_limits(cmd: _Command) -> None:
    if cmd.kind == 'start':
        for value, name in zip(cmd.values[:2], ('X', 'Y'), strict=True):
            if abs(value) > MAX_COORDINATE:
                raise _fail(cmd, f'{name} must be within +-{MAX_COORDINATE:g} m, got '
                            f'{value:g}', _fmt(value))
    elif cmd.kind == 'line':
        (length,) = cmd.values
        if not length > 0.0:
            raise _fail(cmd, f'LENGTH must be positive, got {length:g}', _fmt(length))
        if length > MAX_PATH_LENGTH:
            raise _fail(cmd, f'LENGTH must be at most {MAX_PATH_LENGTH:g} m, got {length:g}',
                        _fmt(length))
    elif cmd.kind == 'arc':
        radius, angle = cmd.values
        if radius == 0.0:
            raise _fail(cmd, 'RADIUS must be nonzero', _fmt(radius))
        if not MIN_RADIUS <= abs(radius) <= MAX_RADIUS:
            raise _fail(cmd, f'|RADIUS| must be within [{MIN_RADIUS:g}, {MAX_RADIUS:g}] m, got '
                        f'{radius:g}', _fmt(radius))
        if angle == 0.0:
            raise _fail(cmd, 'ANGLE_DEG must be nonzero', _fmt(angle))
        if abs(radius) * math.radians(abs(angle)) > MAX_PATH_LENGTH:
            raise _fail(cmd, f'the arc is longer than the path length limit of '
                        f'{MAX_PATH_LENGTH:g} m', _fmt(angle))


def _build(commands: list[_Command]) -> GeometricPath:
    x, y, heading = 0.0, 0.0, 0.0
    segments: list[Segment] = []
    pending_turn: _Command | None = None
    last_segment = max((n for n, c in enumerate(commands) if c.kind in ('line', 'arc')),
                       default=-1)
    for n, cmd in enumerate(commands):
        _check_limits(cmd)
        if cmd.kind == 'start':
            if n != 0:
                raise _fail(cmd, "'start' must be the first statement", 'start')
            x, y, heading = cmd.values[0], cmd.values[1], math.radians(cmd.values[2])
            continue
        if cmd.kind == 'turn':
            (angle,) = cmd.values
            if abs(angle) > 180.0:
                raise _fail(cmd, f'ANGLE_DEG must be within [-180, 180], got {angle:g}',
                            _fmt(angle))
            heading = wrap_angle(heading + math.radians(angle))
            pending_turn = cmd
            continue
        pieces = 1 if cmd.kind == 'line' else _arc_pieces(cmd.values[1], n == last_segment)
        if len(segments) + pieces > MAX_SEGMENTS:
            raise _fail(cmd, f'more than {MAX_SEGMENTS} segments (the limit of a path)')
        try:
            if cmd.kind == 'line':
                new: list[Segment] = [Line.from_heading((x, y), heading, cmd.values[0])]
            else:
                radius, angle = cmd.values
                sweep = math.copysign(math.radians(abs(angle)), radius * angle) / pieces
                new = []
                for _ in range(pieces):
                    new.append(Arc.from_heading((x, y), heading, abs(radius), sweep))
                    (x, y), heading = new[-1].end, new[-1].end_heading
        except PathError as err:
            raise _fail(cmd, str(err)) from err
        segments += new
        pending_turn = None
        (x, y), heading = new[-1].end, new[-1].end_heading
    if pending_turn is not None:
        raise _fail(pending_turn, "a 'turn' must be followed by a 'line' or an 'arc'", 'turn')
    if not segments:
        raise PathSpecError("no segments: a path needs at least one 'line' or 'arc'")
    try:
        return GeometricPath(segments)
    except PathError as err:
        raise PathSpecError(str(err)) from err


def _fmt(value: float) -> str:
    """Shortest text that reads back as the same float (``5.0`` -> ``5``)."""
    value = float(value)
    if value == 0.0:
        return '0'
    text = repr(value)
    return text[:-2] if text.endswith('.0') else text


def path_to_spec(path: GeometricPath) -> str:
    """The text form of ``path``: ``start``, then ``line``/``arc`` per segment and a ``turn`` at
    each heading break larger than :data:`TURN_TOLERANCE`. ``parse_spec_text`` of the result
    rebuilds the path (each segment from the end of the one before, so up to rounding and to
    ``path.position_tolerance``)."""
    heading = path.start_heading
    parts = [f'start {_fmt(path.start[0])} {_fmt(path.start[1])} {_fmt(math.degrees(heading))}']
    for seg in path.segments:
        change = wrap_angle(seg.start_heading - heading)
        if abs(change) > TURN_TOLERANCE:
            parts.append(f'turn {_fmt(math.degrees(change))}')
        if isinstance(seg, Line):
            parts.append(f'line {_fmt(seg.length)}')
        else:
            radius = seg.radius if seg.ccw else -seg.radius
            parts.append(f'arc {_fmt(radius)} {_fmt(math.degrees(abs(seg.sweep)))}')
        heading = seg.end_heading
    return '; '.join(parts)


def load_path_file(path: str | os.PathLike[str]) -> GeometricPath:
    """Read a path file (at most :data:`MAX_FILE_BYTES`, UTF-8): YAML for ``.yaml``/``.yml``,
    the text form otherwise."""
    name = os.fspath(path)
    try:
        text = read_text(name, limit=MAX_FILE_BYTES, what='path file')
    except OSError as err:
        raise PathSpecError(f'cannot read path file {name}: {err.strerror or err}') from err
    except InputFileError as err:
        raise PathSpecError(str(err)) from err
    try:
        if name.lower().endswith(('.yaml', '.yml')):
            return parse_spec_yaml(text)
        return parse_spec_text(text)
    except PathSpecError as err:
        raise PathSpecError(f'{name}: {err}', statement=err.statement,
                            token=err.token) from err

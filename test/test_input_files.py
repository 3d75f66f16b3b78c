"""Every file a tool reads is bounded: an endless one (``/dev/zero``) is refused at once with one
line naming it and the limit, instead of growing the tool to gigabytes; YAML files the tools
read refuse a key given twice (the last would silently win)."""

from __future__ import annotations

import resource
import subprocess
import sys

import pytest

from dpf_control.core.inputs import InputFileError, load_yaml, read_text

MEMORY = 4 << 30
"""The tools run with at most this much address space: an unbounded read fails fast."""


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


@pytest.mark.parametrize('argv, code, needle', [
    (['sweep', '--path-file', '/dev/zero', '--duration', '0.1'], 2,
     '/dev/zero: larger than 50 MiB: not a path file'),
    (['path', '--file', '/dev/zero'], 2, '/dev/zero: larger than 50 MiB: not a path file'),
    (['path', '--csv', '/dev/zero'], 2, '/dev/zero: larger than 50 MiB: not a path file'),
    (['compare', '--controller-file', '/dev/zero', '--quiet'], 1,
     '/dev/zero: larger than 1 MiB: not a controller file'),
    (['record', '--qos-profile-overrides-path', '/dev/zero'], 2,
     '/dev/zero: larger than 1 MiB: not a QoS overrides file'),
    (['run', '/dev/zero'], 2, '/dev/zero: larger than 1 MiB: not a scenario file'),
])
def test_an_endless_input_file_is_refused_at_once(argv, code, needle, tmp_path) -> None:
    tool, *rest = argv
    proc = subprocess.run([sys.executable, '-m', f'dpf_control.tools.{tool}', *rest,
                           *(['--out', str(tmp_path / 'out')] if tool in ('sweep', 'compare')
                             else [])],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path,
                          preexec_fn=_limit_memory)
    assert proc.returncode == code, proc.stderr
    assert needle in proc.stderr, proc.stderr
    assert 'Traceback' not in proc.stderr and 'MemoryError' not in proc.stderr


def test_read_text_bounds_and_decodes(tmp_path) -> None:
    small = tmp_path / 'a.txt'
    small.write_text('line 5\n', encoding='utf-8')
    assert read_text(small, limit=7, what='path file') == 'line 5\n'
    with pytest.raises(InputFileError, match=r'a.txt: larger than 6 bytes: not a path file'):
        read_text(small, limit=6, what='path file')
    (tmp_path / 'b.txt').write_bytes(b'line \xff')
    with pytest.raises(InputFileError, match=r'not a text file \(not UTF-8 at byte 5\)'):
        read_text(tmp_path / 'b.txt', limit=100, what='path file')
    with pytest.raises(OSError):
        read_text(tmp_path / 'missing', limit=100, what='path file')


def test_yaml_keys_given_twice_are_refused() -> None:
    assert load_yaml('a: 1\nb: {c: 2}\n', 'f.yaml') == {'a': 1, 'b': {'c': 2}}
    with pytest.raises(InputFileError, match=r"f.yaml: key 'a' given twice \(line 3\)"):
        load_yaml('a: 1\nb: 2\na: 3\n', 'f.yaml')
    with pytest.raises(InputFileError, match=r"key 'c' given twice \(line 2\)"):
        load_yaml('b: {c: 2,\n  c: 3}\n', 'f.yaml')
    merged = 'base: &b {x: 1, y: 2}\nrun: {<<: *b, y: 3}\n'      # a merge may be overridden
    assert load_yaml(merged)['run'] == {'x': 1, 'y': 3}
    with pytest.raises(InputFileError, match="key 'y' given twice"):
        load_yaml('base: &b {x: 1}\nrun: {<<: *b, y: 3, y: 4}\n')
    with pytest.raises(InputFileError, match='not valid YAML'):
        load_yaml('a: [1\n', 'f.yaml')

"""The bag tools as a user runs them: ``dpf_bag`` (info, record, play, recover), ``dpf_record``,
``dpf_replay``, ``dpf_eval``: usage errors exit 2 naming the option, a damaged, truncated or
non-bag directory exits 1 with one line and no traceback, outputs are never overwritten
without ``--overwrite``. Processes run concurrently (each pays the interpreter start-up)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import pytest

from dpf_control.bags import topics as tp
from dpf_control.bags.bag_qos import make_qos
from dpf_control.bags.bag_summary import describe_bag
from dpf_control.bags.writer import BagRecorder

N = SimpleNamespace(**{k: v.full_name() for k, v in vars(tp).items()
                     if isinstance(v, tp.TopicSpec)})
"""The package's topics by their names in the root namespace (``N.ODOM`` = ``/odom``)."""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def run_all(commands: dict[str, list[str]], cwd: Path) -> dict[str, tuple[int, str, str]]:
    """Run ``python -m MODULE ARGS`` for every entry at once: name -> (code, stdout, stderr)."""
    procs = {name: subprocess.Popen([sys.executable, '-m', *cmd], cwd=cwd, env=_env(),
                                    stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
             for name, cmd in commands.items()}
    out = {}
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=120)
        out[name] = (proc.returncode, stdout, stderr)
    return out


def clock_bytes(t: int) -> bytes:
    return b'\x00\x01\x00\x00' + (t // 10**9).to_bytes(4, 'little') + (t % 10**9).to_bytes(
        4, 'little')


def small_bag(path: Path, n: int = 300, **kwargs: object) -> Path:
    """/clock at 100 Hz and a latched /path-like topic; stamps from 5 s (sim time)."""
    with BagRecorder(path, chunk_size=2048, **kwargs) as rec:  # type: ignore[arg-type]
        rec.add_topic(N.CLOCK, tp.CLOCK.msgtype, qos=[make_qos()])
        rec.add_topic('/desired_speed', 'std_msgs/msg/Float64',
                      qos=[make_qos(transient_local=True, depth=1)])
        rec.custom_data.update({'dpf_control.time_source': 'sim',
                                'dpf_control.wall_start_ns': '1700000000000000000',
                                'dpf_control.wall_end_ns': '1700000003000000000'})
        for k in range(n):
            t = 5 * 10**9 + k * 10**7
            rec.write(N.CLOCK, t, clock_bytes(t))
            if k % 100 == 0:
                rec.write('/desired_speed', t, b'\x00\x01\x00\x00' + bytes(4) + bytes(8))
    return path


# --- info ------------------------------------------------------------------------------------

def test_info_from_the_summary_and_from_a_scan(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import dpf_control.bags.bag_summary as summary_module

    bag = small_bag(tmp_path / 'bag', compression='zstd', max_bag_size=4000)
    with monkeypatch.context() as patch:  # a closed bag is described from its summaries alone
        patch.setattr(summary_module, '_scan', lambda *_: pytest.fail('scanned'))
        desc = describe_bag(bag)
    assert not desc.scanned and len(desc.files) > 1
    assert desc.compression == 'zstd'
    assert desc.message_count == 303
    assert (desc.start_ns, desc.end_ns) == (5 * 10**9, 5 * 10**9 + 299 * 10**7)
    assert desc.sim_range() == (desc.start_ns, desc.end_ns)
    assert desc.wall_range() == (1_700_000_000 * 10**9, 1_700_000_003 * 10**9)
    clock = desc.topics[N.CLOCK]
    assert clock.msgtype == tp.CLOCK.msgtype and clock.message_count == 300
    assert clock.frequency == pytest.approx(300 / 2.99)
    assert desc.topics['/desired_speed'].qos[0].durability.name == 'TRANSIENT_LOCAL'
    assert desc.size == sum(f.stat().st_size for f in bag.glob('*.mcap'))

    unclosed = tmp_path / 'unclosed'  # what a SIGKILL leaves: no metadata, no summary
    unclosed.mkdir()
    for file in sorted(bag.glob('*.mcap')):
        raw = file.read_bytes()
        (unclosed / file.name).write_bytes(raw[: len(raw) - 200])
    scanned = describe_bag(unclosed)
    assert scanned.scanned and scanned.damaged
    assert scanned.topics[N.CLOCK].msgtype == tp.CLOCK.msgtype
    assert 0 < scanned.message_count <= 303


def test_dpf_bag_info_text_json_and_errors(tmp_path: Path,
                                           capsys: pytest.CaptureFixture) -> None:
    from dpf_control.tools import bag as bag_tool

    bag = small_bag(tmp_path / 'bag', compression='lz4')
    truncated = tmp_path / 'truncated'
    truncated.mkdir()
    (truncated / 'truncated.mcap').write_bytes((bag / 'bag.mcap').read_bytes()[:8])
    (tmp_path / 'empty').mkdir()
    results = {}
    for name, argv in {'text': [str(bag)], 'json': [str(bag), '--json'],
                       'truncated': [str(truncated)], 'empty': [str(tmp_path / 'empty')],
                       'missing': [str(tmp_path / 'missing')]}.items():
        code = bag_tool.main(['info', *argv])
        captured = capsys.readouterr()
        results[name] = (code, captured.out, captured.err)
    code, out, err = results['text']
    assert code == 0, err
    assert 'Compression:   lz4' in out and '2.990 s' in out and 'sim' in out
    assert '2023-11-14 22:13:20.000 UTC' in out  # the wall start from the recorder's data
    assert tp.CLOCK.msgtype in out and '100.33 Hz' in out
    code, out, _ = results['json']
    doc = json.loads(out)
    assert code == 0 and doc['message_count'] == 303 and doc['compression'] == 'lz4'
    assert {t['name'] for t in doc['topics']} == {N.CLOCK, '/desired_speed'}
    for name in ('truncated', 'empty', 'missing'):
        code, _, err = results[name]
        assert code == 1, name
        assert err.count('\n') == 1 and err.startswith('dpf_bag info: error: '), err
        assert 'Traceback' not in err


# --- damaged bags, every command ---------------------------------------------------------------

def test_damaged_bags_fail_with_one_line_for_every_command(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from dpf_control.tools import bag as bag_tool
    from dpf_control.tools import evaluate, record

    good = small_bag(tmp_path / 'good')
    raw = (good / 'good.mcap').read_bytes()
    inputs = {'cut8': raw[:8], 'junk': raw[: len(raw) // 2] + os.urandom(4096)
              + raw[len(raw) // 2:], 'flip': bytes(b ^ 0x5A if i % 997 == 500 else b
                                                    for i, b in enumerate(raw))}
    bags = {}
    for name, data in inputs.items():
        bag = tmp_path / name
        shutil.copytree(good, bag)
        (bag / 'good.mcap').unlink()
        (bag / f'{name}.mcap').write_bytes(data)
        meta = (good / 'metadata.yaml').read_text().replace('good.mcap', f'{name}.mcap')
        (bag / 'metadata.yaml').write_text(meta)
        bags[name] = bag
    bags['not_a_bag'] = tmp_path / 'not_a_bag'
    bags['not_a_bag'].mkdir()
    (bags['not_a_bag'] / 'notes.txt').write_text('hello')
    commands = {f'play {name}': ['dpf_control.tools.bag', 'play', str(bag), '-r', '100']
                for name, bag in bags.items()}
    commands['replay junk'] = ['dpf_control.tools.replay', str(bags['junk']), '--rate', '100']
    results = run_all(commands, tmp_path)  # the players start ROS: in processes
    in_process = {f'eval {name}': (evaluate.main, [str(bag)]) for name, bag in bags.items()}
    in_process['recover cut8'] = (bag_tool.main, ['recover', str(bags['cut8'])])
    in_process['recover not_a_bag'] = (record.main, ['--recover', str(bags['not_a_bag'])])
    for name, (main, argv) in in_process.items():
        code = main(argv)
        results[name] = (code, '', capsys.readouterr().err)
    for name, (code, _, err) in results.items():
        assert code == 1, f'{name}: exit {code}\n{err}'
        assert 'Traceback' not in err, name
        lines = [line for line in err.splitlines() if ': error: ' in line]
        assert len(lines) == 1, f'{name}:\n{err}'
        assert name.split()[1] in lines[0] or 'not_a_bag' in lines[0], lines[0]


# --- usage errors and outputs ------------------------------------------------------------------

def usage_error(main: Callable[[list[str]], int], argv: list[str],
                capsys: pytest.CaptureFixture) -> tuple[int, str]:
    """Run a tool's ``main`` in this process; its exit code and stderr (argparse exits)."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0), capsys.readouterr().err


@pytest.mark.parametrize('tool', ['dpf_record', 'dpf_bag record'])
def test_record_usage_errors_exit_2_naming_the_option(tool: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    from dpf_control.tools import bag as bag_tool
    from dpf_control.tools import record

    main = record.main if tool == 'dpf_record' else bag_tool.main
    base = [] if tool == 'dpf_record' else ['record']
    cases = {
        '--discovery-period': ['--discovery-period', '-1'],
        '--flush-interval': ['--flush-interval', 'nan'],
        '--max-bag-duration': ['--max-bag-duration', 'inf'],
        '--max-bag-size': ['--max-bag-size', 'big'],
        '--max-bag-size 1': ['--max-bag-size', '1'],  # below the floor: a file per message
        '--max-bag-size 64k-1': ['--max-bag-size', str(64 * 1024 - 1)],
        '--max-bag-duration 0.5': ['--max-bag-duration', '0.5'],
        '--chunk-size': ['--chunk-size', '0'],
        'TOPIC': ['bad topic'],
        '--regex': ['--regex', '('],
        '--compression': ['--compression', 'gzip'],
        '--qos-profile-overrides-path': ['--qos-profile-overrides-path',
                                         str(tmp_path / 'nothing.yaml')],
    }
    for option, args in cases.items():
        code, err = usage_error(main, base + args, capsys)
        assert code == 2, f'{option}: {code}\n{err}'
        assert option.split()[0] in err and 'Traceback' not in err, err
        if ' ' in option:
            assert 'at least' in err, err


def test_replay_usage_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from dpf_control.tools import replay

    bag = small_bag(tmp_path / 'bag')
    cases = {'--rate': ['--rate', '0'], '--remap': ['--remap', '/a'],
             '--playback-duration': ['--playback-duration', '-2'], '--delay': ['--delay', 'x']}
    for option, args in cases.items():
        code, err = usage_error(replay.main, [str(bag), *args], capsys)
        assert code == 2 and option in err and 'Traceback' not in err, err


def test_existing_output_is_never_overwritten_without_overwrite(tmp_path: Path) -> None:
    from dpf_control.tools.cli import ToolError
    from dpf_control.tools.record import prepare_output

    bag = small_bag(tmp_path / 'bag')
    other = tmp_path / 'notes'
    other.mkdir()
    (other / 'keep.txt').write_text('mine')
    with pytest.raises(ToolError, match='--overwrite'):
        prepare_output(bag, overwrite=False)
    with pytest.raises(ToolError, match='not a bag'):
        prepare_output(other, overwrite=True)
    assert (other / 'keep.txt').read_text() == 'mine'
    prepare_output(bag, overwrite=True)
    assert not bag.exists()
    prepare_output(tmp_path / 'new', overwrite=False)  # nothing there: fine

    existing = small_bag(tmp_path / 'existing')
    before = (existing / 'existing.mcap').read_bytes()
    results = run_all({
        'record': ['dpf_control.tools.record', '-o', str(existing), '--wall-time'],
        'recover': ['dpf_control.tools.bag', 'recover', str(small_bag(tmp_path / 'x')),
                    '-o', str(existing)],
    }, tmp_path)
    for name, (code, _, err) in results.items():
        assert code == 1 and 'exists' in err and 'Traceback' not in err, (name, err)
    assert (existing / 'existing.mcap').read_bytes() == before


def test_dpf_bag_help_lists_the_commands(capsys: pytest.CaptureFixture) -> None:
    from dpf_control.tools import bag as bag_tool

    assert usage_error(bag_tool.main, ['--help'], capsys)[0] == 0
    assert usage_error(bag_tool.main, [], capsys)[0] == 2
    with pytest.raises(SystemExit):
        bag_tool.main(['--help'])
    out = capsys.readouterr().out
    assert all(word in out for word in ('info', 'record', 'play', 'recover'))


def test_dpf_bag_passes_every_option_through(monkeypatch: pytest.MonkeyPatch,
                                             tmp_path: Path) -> None:
    """``dpf_bag record``/``play`` hand their options to the same commands as ``dpf_record``/
    ``dpf_replay`` (the commands themselves are tested with real nodes)."""
    from dpf_control.tools import bag as bag_tool
    from dpf_control.tools import record, replay

    calls: dict[str, tuple[tuple, dict]] = {}
    monkeypatch.setattr(record, 'record_command',
                        lambda *a, **k: calls.setdefault('record', (a, k)) and 0)
    monkeypatch.setattr(replay, 'replay_command',
                        lambda *a, **k: calls.setdefault('play', (a, k)) and 0)
    qos = tmp_path / 'qos.yaml'
    qos.write_text('/odom: {reliability: best_effort}\n')
    assert bag_tool.main(['record', '-o', 'out', 'odom', '-e', '^/r1', '-x', 'secret',
                         '--compression', 'zstd', '--max-bag-size', '2M',
                         '--max-bag-duration', '30', '--qos-profile-overrides-path', str(qos),
                         '--use-sim-time', '--overwrite', '--ros-args', '-r',
                         '__ns:=/r1']) == 0
    (options,), kwargs = calls['record']
    assert options.output == Path('out') and options.topics == ('odom',)
    assert options.regex == '^/r1' and options.exclude == 'secret'
    assert options.compression == 'zstd' and options.max_bag_size == 2 * 2**20
    assert options.max_bag_duration == 30.0 and options.time_source == 'sim'
    assert options.qos_overrides['/odom'].reliable is False and kwargs['overwrite']
    assert kwargs['ros_args'] == ['--ros-args', '-r', '__ns:=/r1']
    assert bag_tool.main(['play', 'a', 'b', '-r', '2', '--remap', '/odom:=/r1/odom',
                         '--playback-duration', '5', '--delay', '1', '-x', 'clock',
                         '--clock', '50']) == 0
    args, kwargs = calls['play']
    assert args == ([Path('a'), Path('b')],)
    assert kwargs['remap'] == {'/odom': '/r1/odom'} and kwargs['rate'] == 2.0
    assert kwargs['playback_duration'] == 5.0 and kwargs['delay'] == 1.0
    assert kwargs['exclude'] == 'clock' and kwargs['clock_hz'] == 50.0


def test_info_of_a_sqlite3_bag(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from dpf_control.bags.typestore import jazzy_typestore

    store = jazzy_typestore()
    bag = tmp_path / 'sql'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection(N.CLOCK, tp.CLOCK.msgtype, typestore=store)
        for k in range(10):
            writer.write(conn, 10**9 + k * 10**8, clock_bytes(10**9 + k * 10**8))
    desc = describe_bag(bag)
    assert desc.storage == 'sqlite3' and desc.message_count == 10
    assert desc.topics[N.CLOCK].message_count == 10
    assert (desc.start_ns, desc.end_ns) == (10**9, 10**9 + 9 * 10**8)
    assert desc.size > 0 and desc.time_source == 'sim'


# --- info checks the file list and the counts of metadata.yaml ---------------------------------

def test_info_fails_on_a_listed_file_missing_or_counts_that_differ(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    import yaml

    from dpf_control.tools import bag as bag_tool

    bag = small_bag(tmp_path / 'bag', compression='zstd', max_bag_size=4000)
    names = sorted(p.name for p in bag.glob('*.mcap'))
    assert len(names) > 2
    assert bag_tool.main(['info', str(bag)]) == 0
    capsys.readouterr()
    missing = tmp_path / 'missing'
    shutil.copytree(bag, missing)
    (missing / names[1]).unlink()
    recounted = tmp_path / 'recounted'
    shutil.copytree(bag, recounted)
    meta = yaml.safe_load((recounted / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['message_count'] += 7
    (recounted / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    for damaged, needle in ((missing, f'{names[1]} is missing'),
                            (recounted, 'metadata.yaml counts 310 messages, the files hold 303')):
        code = bag_tool.main(['info', str(damaged)])
        out, err = capsys.readouterr()
        assert code == 1, (damaged.name, out, err)
        assert needle in out, out  # said where the files are listed
        lines = [line for line in err.splitlines() if line]
        assert len(lines) == 1 and needle in lines[0] and 'Traceback' not in err, err
    assert not describe_bag(missing).files[1].size


# --- damaged bags: one clear line, no Python internals -----------------------------------------

def test_damage_is_named_in_words_not_in_python_internals(tmp_path: Path) -> None:
    import struct

    from dpf_control.bags.errors import BagError, describe_damage
    from dpf_control.bags.reader import bag_info, read_messages

    bag = small_bag(tmp_path / 'bag')
    raw = bytearray((bag / 'bag.mcap').read_bytes())
    footer = len(raw) - 8 - 4 - 8 - 8 - 9
    summary_start, = struct.unpack_from('<Q', raw, footer + 9)
    raw[summary_start + 8] = 0x80  # the top byte of the first summary record's length
    (bag / 'bag.mcap').write_bytes(bytes(raw))
    for read in (bag_info, lambda b: list(read_messages(b))):
        with pytest.raises(BagError) as err:
            read(bag)
        text = str(err.value)
        assert 'index-sized' not in text and 'cannot fit' not in text, text
        assert 'a record length is out of range' in text and str(bag) in text
    cut = describe_damage(TypeError('ord() expected a character, but string of length 0 found'))
    assert cut == 'a record is cut short (the file ends early)'
    torn = tmp_path / 'torn'  # scanned by info: the note says it in the same words
    torn.mkdir()
    good = small_bag(tmp_path / 'good')
    (torn / 'torn.mcap').write_bytes((good / 'good.mcap').read_bytes()[:5000])
    (note,) = [f.note for f in describe_bag(torn).files]
    assert 'cut short' in note and 'EndOfFile' not in note, note

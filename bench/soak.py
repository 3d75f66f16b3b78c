"""Recording soak: the full closed loop recorded, the recorder SIGKILLed, the bag recovered.

``make soak`` (``python -m bench.soak [--duration S] [--kills N] [--seed K]``; not part of
``make test``): the simulator and the controller run in lockstep in this process (as ``dpf_run``
runs them, ``dpf_control.ros.runner``), on the ``mixed_path`` scenario held on far past its end,
while ``dpf_record`` records every topic of the package from its own process, with compression
and splitting (zstd and lz4, by size and by duration, in turn). At random moments (seeded) the
recorder is killed with SIGKILL, ``dpf_bag recover`` rebuilds its bag, a new recorder starts,
and the recovered bag is checked in a process of its own (the loop keeps running meanwhile):

- ``dpf_bag recover`` and then ``dpf_bag info`` exit 0; the split and the compression are kept
  (every file's chunks compressed as asked, more than one file where the bag is long enough);
- rosbags reads every message ``metadata.yaml`` counts, and the ``mcap`` reader reads every
  message of every file, CRCs checked;
- losses, from the odometry's stamps (one per lockstep step): in the middle of the bag (gaps:
  the recorder fell behind and the middleware dropped them) and at its end, what the kill lost:
  the steps published before the kill that the bag lacks, their bytes estimated from the bag's
  own bytes per step, against one chunk (``--chunk-size``, the recorder's default 256 KiB).

Prints one line per kill and the totals; exits 1 if a bag fails a check or a kill lost more
than one chunk (plus :data:`IN_FLIGHT_STEPS` steps: the recorder's last 2 ms take, the
messages in flight). Bags are removed once checked (``--keep`` keeps them).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

CHUNK_SIZE = 256 * 1024
IN_FLIGHT_STEPS = 50
"""Steps allowed beyond the open chunk: those in the recorder's last 2 ms take, in flight."""
SPLITS = (('zstd', ['--max-bag-size', '2M']), ('lz4', ['--max-bag-duration', '5']),
          ('lz4', ['--max-bag-size', '1M']), ('zstd', ['--max-bag-duration', '3']))
"""Compression and split of the successive recordings (in turn)."""


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _stamp(data: bytes) -> int:
    sec, nanosec = struct.unpack_from('<iI', data, 4)
    return sec * 1_000_000_000 + nanosec


# --- checking one recovered bag (run in a process of its own) -----------------------------------

def check_bag(bag: Path, compression: str) -> dict[str, Any]:
    """Read ``bag`` with rosbags and with ``mcap``; the odometry's stamps and the byte counts."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    from dpf_control.bags.metadata import read_metadata

    meta = read_metadata(bag)
    files = [bag / name for name in meta['relative_file_paths']]
    out: dict[str, Any] = {'files': len(files), 'metadata_count': meta['message_count']}
    stamps: list[int] = []
    count = size = 0
    with Reader(bag) as reader:
        odom = [c for c in reader.connections if c.topic == '/odom']
        for conn, _t, data in reader.messages():
            count += 1
            size += len(data) + 31  # the Message record's header
            if conn in odom:
                stamps.append(_stamp(data))
    out['rosbags_count'] = count
    out['bytes'] = size
    out['disk_bytes'] = sum(f.stat().st_size for f in files)
    mcap_count = 0
    chunk_compressions: set[str] = set()
    for file in files:
        with file.open('rb') as stream:
            reader = make_reader(stream, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None:
                out['error'] = f'{file.name}: no summary'
                continue
            chunk_compressions |= {c.compression for c in summary.chunk_indexes}
            for _ in reader.iter_messages():
                mcap_count += 1
    out['mcap_count'] = mcap_count
    out['compressions'] = sorted(chunk_compressions)
    distinct = sorted(set(stamps))
    out['odom_first'], out['odom_last'] = (distinct[0], distinct[-1]) if distinct else (0, 0)
    steps = [b - a for a, b in itertools.pairwise(distinct)]
    period = min(steps) if steps else 0
    out['period'] = period
    out['odom_steps'] = len(distinct)
    out['gap_steps'] = sum(round(s / period) - 1 for s in steps) if period else 0
    problems = []
    if not count == mcap_count == meta['message_count']:
        problems.append(f'counts differ: rosbags {count}, mcap {mcap_count}, '
                        f'metadata {meta["message_count"]}')
    if chunk_compressions and chunk_compressions != {compression}:
        problems.append(f'chunks {sorted(chunk_compressions)}, recorded {compression}')
    if 'error' in out:
        problems.append(out['error'])
    out['problems'] = problems
    return out


# --- the soak ---------------------------------------------------------------------------------

class Loop:
    """The closed loop in lockstep in this process, and what it published (from its taps)."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.parameter import Parameter

        from dpf_control.analysis.scenario import load_runs
        from dpf_control.ros.controller_node import ControllerNode
        from dpf_control.ros.rosutil import make_executor
        from dpf_control.ros.runner import Driver, controller_parameters, simulator_parameters
        from dpf_control.ros.simulator_node import SimulatorNode

        run = load_runs(Path(__file__).resolve().parent.parent / 'config' / 'scenarios'
                        / 'mixed_path.yaml')[0]
        run = dataclasses.replace(run, duration=1e7)  # held on at the end of the path
        self.context = rclpy.Context()
        rclpy.init(args=['--ros-args', '--log-level', 'error'], context=self.context,
                   domain_id=domain)
        self.executor = make_executor(self.context)
        self.odom_published = 0
        self.last_odom = 0
        self.bytes_published = 0
        self.sim = SimulatorNode(context=self.context, tap=self._tap, parameter_overrides=[
            Parameter(k, value=v) for k, v in simulator_parameters(run).items()])
        self.ctl = ControllerNode(context=self.context, tap=self._tap, parameter_overrides=[
            Parameter(k, value=v) for k, v in controller_parameters(run).items()])
        self.driver = Driver(run, context=self.context)
        for node in (self.sim, self.ctl, self.driver):
            self.executor.add_node(node)
        self.period_ns = round(run.control_period * 1e9)

    def _tap(self, topic: str, data: bytes) -> None:
        self.bytes_published += len(data) + 31
        if topic == '/odom':
            self.odom_published += 1
            self.last_odom = _stamp(data)

    def start(self) -> None:
        from dpf_control.ros.rosutil import spin_until

        d = self.driver

        def ready() -> bool:  # the controller hears the driver, the two nodes each other
            return (d.count_subscribers('/path') >= 1 and d.count_subscribers('/desired_speed')
                    >= 1 and d.count_subscribers('/odom') >= 1
                    and d.count_subscribers('/wheel_torques') >= 1)

        if not spin_until(self.executor, ready, 20.0):
            raise RuntimeError('the loop did not match')
        self.driver.start()

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        for node in (self.sim, self.ctl, self.driver):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        self.context.try_shutdown()


def _recorder(bag: Path, compression: str, split: list[str], env: dict[str, str]
              ) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, '-m', 'dpf_control.tools.record', '-o', str(bag), '--compression',
         compression, *split], env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)


def _recording(bag: Path) -> bool:
    """The recorder has written its first chunk."""
    return any(f.stat().st_size > 4096 for f in bag.glob('*.mcap'))


def soak(duration: float, kills: int, seed: int, out: Path, keep: bool, domain: int) -> int:
    rng = random.Random(seed)
    env = _env(domain)
    loop = Loop(domain)
    loop.start()
    mean_life = duration / kills
    started = time.monotonic()
    rows: list[dict[str, Any]] = []
    checks: list[tuple[int, subprocess.Popen[str], Path]] = []
    failures = 0
    print(f'soak: {kills} kills over {duration:g} s, seed {seed}, domain {domain}, in {out}',
          flush=True)
    try:
        for k in range(kills):
            compression, split = SPLITS[k % len(SPLITS)]
            bag = out / f'bag{k:02d}'
            proc = _recorder(bag, compression, split, env)
            deadline = time.monotonic() + 30.0
            while not _recording(bag) and time.monotonic() < deadline:
                loop.spin(0.05)
            life = rng.uniform(0.3, 1.7) * mean_life
            loop.spin(life)
            at_kill, odom_at_kill = loop.last_odom, loop.odom_published
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            recover = subprocess.run([sys.executable, '-m', 'dpf_control.tools.bag', 'recover',
                                      str(bag)], env=env, capture_output=True, text=True,
                                     timeout=600)
            info = subprocess.run([sys.executable, '-m', 'dpf_control.tools.bag', 'info',
                                   str(bag)], env=env, capture_output=True, text=True,
                                  timeout=600) if recover.returncode == 0 else recover
            row = {'kill': k, 'compression': compression, 'split': ' '.join(split),
                   'life_s': round(life, 1), 'at_kill': at_kill, 'odom_at_kill': odom_at_kill,
                   'recover_exit': recover.returncode, 'info_exit': info.returncode,
                   'recover_out': (recover.stdout + recover.stderr).strip().splitlines()[:1]}
            rows.append(row)
            checks.append((k, subprocess.Popen(
                [sys.executable, '-m', 'bench.soak', '--check', str(bag), compression],
                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), bag))
            loop.spin(0.1)
        loop.spin(1.0)
        for k, check, bag in checks:
            while check.poll() is None:
                loop.spin(0.2)
            stdout, stderr = check.communicate()
            row = rows[k]
            try:
                row.update(json.loads(stdout))
            except ValueError:
                row['problems'] = [f'check failed: {stderr.strip()[-300:]}']
            if not keep:
                shutil.rmtree(bag, ignore_errors=True)
    finally:
        loop.close()
    period = loop.period_ns
    total_lost = total_gap = 0
    for row in rows:
        problems = list(row.get('problems', []))
        if row['recover_exit'] or row['info_exit']:
            problems.append(f'recover exit {row["recover_exit"]}, info exit {row["info_exit"]}')
        steps = row.get('odom_steps', 0)
        lost = round((row['at_kill'] - row.get('odom_last', row['at_kill'])) / period)
        per_step = row.get('bytes', 0) / steps if steps else 0.0
        row['lost_steps'] = lost
        row['lost_bytes'] = round(lost * per_step)
        total_lost += lost
        total_gap += row.get('gap_steps', 0)
        if row['lost_bytes'] > CHUNK_SIZE + IN_FLIGHT_STEPS * per_step:
            problems.append(f'lost {row["lost_bytes"]} B, more than one chunk')
        limit = {'2M': 2 * 2**20, '1M': 2**20}.get(row['split'].split()[-1], 0)
        if limit and row.get('files', 0) < 2 and row.get('disk_bytes', 0) > 2 * limit:
            problems.append('not split')
        row['problems'] = problems
        failures += bool(problems)
        print(f'kill {row["kill"]:2d} {row["compression"]:4s} {row["split"]:<22s} '
              f'after {row["life_s"]:6.1f} s: {row.get("files", 0):3d} files, '
              f'{row.get("rosbags_count", 0):9d} messages (rosbags = mcap = metadata: '
              f'{row.get("rosbags_count") == row.get("mcap_count") == row.get("metadata_count")}'
              f'), {steps:8d} steps, mid gaps {row.get("gap_steps", 0):5d} steps, lost at the '
              f'kill {lost:5d} steps = {row["lost_bytes"] / 1024:7.1f} KiB'
              + (f'  PROBLEMS: {"; ".join(problems)}' if problems else ''), flush=True)
    worst = max((r['lost_bytes'] for r in rows), default=0)
    print(f'soak: {len(rows)} kills, {failures} with problems; lost at the kills '
          f'{total_lost} steps in all, at most {worst / 1024:.1f} KiB in one kill (a chunk is '
          f'{CHUNK_SIZE // 1024} KiB); {total_gap} steps missing in the middle of bags; '
          f'{loop.odom_published} odometry messages published in '
          f'{time.monotonic() - started:.0f} s', flush=True)
    return 1 if failures else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m bench.soak', description=__doc__.split(
        '\n\n')[0])
    parser.add_argument('--duration', type=float, default=1800.0,
                        help='wall seconds of the soak (default: %(default)s)')
    parser.add_argument('--kills', type=int, default=20, help='SIGKILLs (default: %(default)s)')
    parser.add_argument('--seed', type=int, default=1, help='seed of the kill times')
    parser.add_argument('--out', type=Path, default=None, help='bags here (default: a temp dir)')
    parser.add_argument('--keep', action='store_true', help='keep the bags')
    parser.add_argument('--domain', type=int, default=None,
                        help='ROS domain (default: 100 + pid %% 100)')
    parser.add_argument('--check', nargs=2, metavar=('BAG', 'COMPRESSION'),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.check:
        print(json.dumps(check_bag(Path(args.check[0]), args.check[1])))
        return 0
    if not (args.duration > 0 and args.kills > 0):
        parser.error('--duration and --kills must be > 0')
    out = args.out or Path(tempfile.mkdtemp(prefix='dpf_soak_'))
    out.mkdir(parents=True, exist_ok=True)
    domain = args.domain if args.domain is not None else 100 + os.getpid() % 100
    return soak(args.duration, args.kills, args.seed, out, args.keep, domain)


if __name__ == '__main__':
    sys.exit(main())

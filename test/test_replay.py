"""Player in-process and dpf_replay as a process: bytes, timing, clock, filters, pause."""

from __future__ import annotations

import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from dpf_control.bags import topics as tp
from dpf_control.bags.bag_qos import make_qos
from dpf_control.bags.reader import read_messages
from dpf_control.bags.writer import BagRecorder
from dpf_control.ros.player import Player
from dpf_control.ros.qos import qos_profile
from dpf_control.ros.rosutil import call_service, message_class, spin_until

N = SimpleNamespace(**{k: v.full_name() for k, v in vars(tp).items()
                     if isinstance(v, tp.TopicSpec)})
"""The package's topics by their names in the root namespace (``N.ODOM`` = ``/odom``)."""

pytestmark = pytest.mark.ros

T0 = 100_000_000_000
"""First stamp of the test bag (100 s, like a simulation clock)."""
N_ODOM = 50
ODOM_PERIOD = 20_000_000


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    """One second: /odom at 50 Hz, /desired_speed at 10 Hz, /clock at 100 Hz, one /path."""
    from nav_msgs.msg import Odometry, Path
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    path = tmp_path / 'bag'
    with BagRecorder(path) as rec:
        for spec in (tp.ODOM, tp.DESIRED_SPEED, tp.CLOCK, tp.PATH):
            rec.add_topic(
                spec.full_name(),
                spec.msgtype,
                qos=[make_qos(transient_local=spec.latched, depth=1 if spec.latched else 10)],
            )
        route = Path()
        route.header.frame_id = 'odom'
        rec.write(N.PATH, T0, serialize_message(route))
        for k in range(100):
            t = T0 + k * 10_000_000
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(t, 1_000_000_000)
            rec.write(N.CLOCK, t, serialize_message(clock))
            if k % 2 == 0:
                odom = Odometry()
                odom.pose.pose.position.x = float(k // 2)
                rec.write(N.ODOM, t, serialize_message(odom))
            if k % 10 == 0:
                rec.write(N.DESIRED_SPEED, t, serialize_message(Float64(data=k / 10)))
    return path


class Sink:
    """Raw subscriptions recording (monotonic arrival time, bytes) per topic."""

    def __init__(self, node: Node, names: list[str]) -> None:
        self.node = node
        self.got: dict[str, list[tuple[float, bytes]]] = {name: [] for name in names}
        self.subs = []
        for name in names:
            spec = tp.topic_spec(name)
            self.subs.append(
                node.create_subscription(
                    message_class(spec.msgtype),
                    name,
                    lambda data, name=name: self.got[name].append((time.monotonic(), data)),
                    qos_profile(spec, depth=200),
                    raw=True,
                )
            )

    def data(self, name: str) -> list[bytes]:
        return [d for _, d in self.got[name]]

    def times(self, name: str) -> list[float]:
        return [t for t, _ in self.got[name]]


ARRIVAL = 10.0
"""Deadline (s) for published messages to reach the sink (a condition, not a pause)."""


def all_arrived(executor, sink: Sink, stats, extra=lambda: True) -> bool:
    """Spin until the sink holds every message the player published on its topics (and
    ``extra()`` holds)."""
    return spin_until(executor, lambda: extra() and all(
        len(sink.got[name]) == count for name, count in stats.published.items()
        if name in sink.got), ARRIVAL)


def make_player(ros_context, executor, bag: Path, sink_topics: list[str], **kwargs):
    player = Player(bag, context=ros_context, **kwargs)
    node = Node('sink', context=ros_context)
    executor.add_node(player)
    executor.add_node(node)
    sink = Sink(node, sink_topics)
    topics = [t for t in sink_topics if t in player.topics]
    assert player.wait_for_subscribers(executor, 5.0, topics)
    assert spin_until(
        executor,
        lambda: all(s.get_publisher_count() for s in sink.subs if s.topic_name in topics),
        5,
    )
    return player, sink


def bag_bytes(bag: Path, topic: str, start: int | None = None) -> list[bytes]:
    return [m.data for m in read_messages(bag, [topic], start=start)]


def _play_odom(ros_context, executor, bag, rate):
    names = [N.ODOM, N.DESIRED_SPEED, N.CLOCK, N.PATH]
    player, sink = make_player(ros_context, executor, bag, names, rate=rate)
    stats = player.play(executor)
    assert all_arrived(executor, sink, stats)
    return names, stats, sink


@pytest.mark.parametrize('rate', [1.0, 2.0])
def test_bytes_identical(ros_context, executor, bag, rate):
    names, stats, sink = _play_odom(ros_context, executor, bag, rate)
    for name in names:
        assert sink.data(name) == bag_bytes(bag, name), name
    assert stats.published == {
        N.ODOM: 50,
        N.DESIRED_SPEED: 10,
        N.CLOCK: 100,
        N.PATH: 1,
    }
    assert stats.loops == 1
    arrivals = sink.times(N.ODOM)
    # the bag's 0.98 s last a little less than that at rate 2 (a lower bound: load only adds)
    assert arrivals[-1] - arrivals[0] >= 0.98 / rate - 0.02


@pytest.mark.timing
@pytest.mark.parametrize('rate', [1.0, 2.0])
def test_timing(ros_context, executor, bag, rate, capsys):
    _, stats, sink = _play_odom(ros_context, executor, bag, rate)
    arrivals = sink.times(N.ODOM)
    scheduled = [i * ODOM_PERIOD / 1e9 / rate for i in range(N_ODOM)]
    offset = statistics.median(a - s for a, s in zip(arrivals, scheduled, strict=True))
    errors = [abs(a - s - offset) for a, s in zip(arrivals, scheduled, strict=True)]
    assert abs((arrivals[-1] - arrivals[0]) - 0.98 / rate) < 0.02
    assert stats.wall_duration < 0.99 / rate + 0.2
    assert statistics.median(errors) < 0.003
    assert max(errors) < 0.03
    assert stats.lateness_median < 0.002
    assert stats.lateness_quantile(0.99) < 0.02
    with capsys.disabled():
        print(
            f'\nreplay rate {rate:g}: lateness median {stats.lateness_median * 1e3:.3f} ms, '
            f'p99 {stats.lateness_quantile(0.99) * 1e3:.3f} ms; /odom arrival error median '
            f'{statistics.median(errors) * 1e3:.3f} ms, max {max(errors) * 1e3:.3f} ms'
        )


def _play_with_clock(ros_context, executor, bag, rate):
    from rosgraph_msgs.msg import Clock

    player, sink = make_player(
        ros_context, executor, bag, [N.CLOCK, N.ODOM], rate=rate, clock_hz=100.0
    )
    assert N.CLOCK not in player.topics
    stats = player.play(executor)
    assert all_arrived(executor, sink, stats, lambda: len(sink.got[N.CLOCK]) >= 2)
    clocks = [(t, deserialize_message(data, Clock).clock) for t, data in sink.got[N.CLOCK]]
    return sink, clocks, [c.sec * 10**9 + c.nanosec for _, c in clocks]


def test_clock_publishes_bag_time_instead_of_recorded_clock(ros_context, executor, bag):
    sink, _, values = _play_with_clock(ros_context, executor, bag, 2.0)
    assert len(values) >= 2
    assert values == sorted(values)
    assert T0 <= values[0] < T0 + 20_000_000
    assert values[-1] <= T0 + 1_000_000_000
    assert set(sink.data(N.CLOCK)).isdisjoint(bag_bytes(bag, N.CLOCK))


@pytest.mark.timing
def test_clock_runs_at_the_rate(ros_context, executor, bag):
    rate = 2.0
    _, clocks, values = _play_with_clock(ros_context, executor, bag, rate)
    assert 30 <= len(values) <= 60  # 100 Hz for ~0.5 s wall
    first_arrival = clocks[0][0]
    for (arrival, _), value in zip(clocks, values, strict=True):  # bag time runs at rate
        expected = values[0] + (arrival - first_arrival) * rate * 1e9
        assert abs(value - expected) < 15_000_000


def test_topics_filter(ros_context, executor, bag):
    player, sink = make_player(
        ros_context,
        executor,
        bag,
        [N.ODOM, N.DESIRED_SPEED],
        topics=[N.ODOM],
        rate=4.0,
    )
    assert player.topics == [N.ODOM]
    stats = player.play(executor)
    assert all_arrived(executor, sink, stats)
    assert stats.published == {N.ODOM: N_ODOM}
    assert len(sink.got[N.ODOM]) == N_ODOM
    assert sink.got[N.DESIRED_SPEED] == []


def _play_from_offset(ros_context, executor, bag):
    player, sink = make_player(ros_context, executor, bag, [N.ODOM], start_offset=0.5)
    started = time.monotonic()
    stats = player.play(executor)
    assert all_arrived(executor, sink, stats)
    return started, stats, sink


def test_start_offset_skips(ros_context, executor, bag):
    _, _, sink = _play_from_offset(ros_context, executor, bag)
    offset = T0 + 500_000_000
    assert sink.data(N.ODOM) == bag_bytes(bag, N.ODOM, start=offset)
    assert len(sink.got[N.ODOM]) == 25
    arrivals = sink.times(N.ODOM)
    assert arrivals[-1] - arrivals[0] >= 0.48 - 0.02  # the half played at rate 1


@pytest.mark.timing
def test_start_offset_starts_at_once(ros_context, executor, bag):
    started, stats, sink = _play_from_offset(ros_context, executor, bag)
    arrivals = sink.times(N.ODOM)
    assert arrivals[0] - started < 0.25  # no wait for the skipped 0.5 s
    assert abs((arrivals[-1] - arrivals[0]) - 0.48) < 0.02
    assert stats.wall_duration < 0.7


def test_start_paused_until_resume_service(ros_context, executor, bag):
    from std_srvs.srv import Trigger

    player, sink = make_player(
        ros_context, executor, bag, [N.ODOM], start_paused=True, rate=4.0
    )
    caller = Node('caller', context=ros_context)
    executor.add_node(caller)
    client = caller.create_client(Trigger, '/dpf_player/resume')
    assert spin_until(executor, client.service_is_ready, 5.0)
    responses = []

    def call_once() -> None:
        timer.cancel()
        client.call_async(Trigger.Request()).add_done_callback(
            lambda f: responses.append(f.result())
        )

    started = time.monotonic()
    timer = caller.create_timer(0.3, call_once)
    stats = player.play(executor)
    assert all_arrived(executor, sink, stats, lambda: bool(responses))
    assert responses and responses[0].success
    assert not player.paused
    assert len(sink.got[N.ODOM]) == N_ODOM
    assert sink.times(N.ODOM)[0] - started >= 0.29
    assert stats.wall_duration >= 0.29 + 0.24


def test_loop_until_stopped(ros_context, executor, bag):
    player, sink = make_player(
        ros_context, executor, bag, [N.ODOM], rate=8.0, loop=True, topics=[N.ODOM]
    )
    target = 2 * N_ODOM + 10
    original = sink.subs[0].callback

    def count_and_stop(data: bytes) -> None:
        original(data)
        if len(sink.got[N.ODOM]) >= target:
            player.stop()

    sink.subs[0].callback = count_and_stop
    stats = player.play(executor)
    assert spin_until(executor, lambda: len(sink.got[N.ODOM]) >= target, ARRIVAL)
    assert stats.loops >= 2
    expected = bag_bytes(bag, N.ODOM) * 3
    got = sink.data(N.ODOM)
    assert got == expected[: len(got)]
    assert len(got) >= target


def test_path_is_latched_for_late_subscribers(ros_context, executor, bag):
    player = Player(bag, context=ros_context, topics=[N.PATH])
    executor.add_node(player)
    player.play(executor)
    late = Node('late', context=ros_context)
    executor.add_node(late)
    sink = Sink(late, [N.PATH])
    assert spin_until(executor, lambda: sink.got[N.PATH], 5.0)
    assert sink.data(N.PATH) == bag_bytes(bag, N.PATH)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = os.environ['ROS_DOMAIN_ID']  # the conftest's DOMAIN_ID
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def test_cli_start_paused_resume_and_play(ros_context, executor, bag):
    from std_srvs.srv import Trigger

    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'dpf_control.tools.replay',
            str(bag),
            '--start-paused',
            '--rate',
            '4',
            '--topics',
            N.ODOM,
            N.PATH,
        ],
        env=_env(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        node = Node('cli_sink', context=ros_context)
        executor.add_node(node)
        sink = Sink(node, [N.ODOM, N.PATH])
        client = node.create_client(Trigger, '/dpf_player/resume')
        assert spin_until(
            executor,
            lambda: client.service_is_ready() and all(s.get_publisher_count() for s in sink.subs),
            8.0,
        ), proc.stderr
        response = call_service(executor, client, Trigger.Request(), timeout=8.0)
        assert response is not None and response.success
        assert spin_until(executor, lambda: len(sink.got[N.ODOM]) == N_ODOM, 5.0)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert sink.data(N.ODOM) == bag_bytes(bag, N.ODOM)
    assert sink.data(N.PATH) == bag_bytes(bag, N.PATH)
    assert f'published {N_ODOM + 1} messages' in out
    assert 'lateness: median' in out


# --- several bags, remapping, filters, duration, run-time control ------------------------------

def _odom_bytes(x: float) -> bytes:
    from nav_msgs.msg import Odometry

    odom = Odometry()
    odom.pose.pose.position.x = x
    return bytes(serialize_message(odom))


class RawSink:
    """Raw Odometry subscription on any topic name."""

    def __init__(self, ros_context, executor, topic: str) -> None:
        from nav_msgs.msg import Odometry

        self.node = Node(f'raw_sink_{topic.strip("/").replace("/", "_")}', context=ros_context)
        executor.add_node(self.node)
        self.got: list[bytes] = []
        self.sub = self.node.create_subscription(Odometry, topic, self.got.append,
                                                 qos_profile(tp.ODOM, depth=500), raw=True)


def test_several_bags_merge_in_time_order_remapped(ros_context, executor, bag, tmp_path):
    """A split, zstd-compressed second bag interleaves with the first, published remapped."""
    other = tmp_path / 'other'
    with BagRecorder(other, compression='zstd', max_bag_size=3000, chunk_size=1024) as rec:
        rec.add_topic(N.ODOM, tp.ODOM.msgtype, qos=[make_qos()])
        for k in range(N_ODOM):
            rec.write(N.ODOM, T0 + 5_000_000 + k * ODOM_PERIOD, _odom_bytes(1000.0 + k))
    assert len(list(other.glob('*.mcap'))) > 1
    player = Player([bag, other], context=ros_context, topics=[N.ODOM], rate=4.0,
                    remap={N.ODOM: '/r1/odom'})
    executor.add_node(player)
    remapped = RawSink(ros_context, executor, '/r1/odom')
    plain = RawSink(ros_context, executor, N.ODOM)
    assert spin_until(executor, lambda: remapped.sub.get_publisher_count() == 1, 5.0)
    assert plain.sub.get_publisher_count() == 0
    stats = player.play(executor)
    assert spin_until(executor, lambda: len(remapped.got) == 2 * N_ODOM, 5.0)
    first, second = bag_bytes(bag, N.ODOM), bag_bytes(other, N.ODOM)
    expected = [m for pair in zip(first, second, strict=True) for m in pair]
    assert remapped.got == expected
    assert stats.published == {N.ODOM: 2 * N_ODOM} and plain.got == []


def test_regex_exclude_and_playback_duration(ros_context, executor, bag):
    player, sink = make_player(ros_context, executor, bag, [N.ODOM, N.CLOCK],
                               regex='^/(odom|clock|path)$', exclude='^/(clock|path)',
                               playback_duration=0.3, rate=4.0)
    assert player.topics == [N.ODOM]
    stats = player.play(executor)
    assert spin_until(executor, lambda: len(sink.got[N.ODOM]) == 16, 5.0)
    assert stats.published == {N.ODOM: 16}  # stamps 0, 20, ..., 300 ms
    assert sink.data(N.ODOM) == bag_bytes(bag, N.ODOM)[:16]
    assert sink.got[N.CLOCK] == []


def test_play_next_is_paused_rate_parameter_and_toggle(ros_context, executor, bag):
    """Paused: three play_next calls publish exactly three messages; is_paused says so; the
    rate parameter changes the rate; toggle_paused plays the rest."""
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    player, sink = make_player(ros_context, executor, bag, [N.ODOM],
                               topics=[N.ODOM], start_paused=True)
    caller = Node('caller', context=ros_context)
    executor.add_node(caller)
    clients = {name: caller.create_client(Trigger, f'/dpf_player/{name}')
               for name in ('play_next', 'is_paused', 'toggle_paused')}
    assert spin_until(executor, lambda: all(c.service_is_ready() for c in clients.values()),
                      5.0)
    log: list[tuple[str, bool, int]] = []
    pending: list[object] = []
    script = ['play_next', 'play_next', 'play_next', 'is_paused', 'rate', 'toggle_paused']

    def step() -> None:
        """Next call of the script once the previous one is answered (and delivered)."""
        if pending or not script:
            return
        if log and log[-1][0] == 'play_next' and len(sink.got[N.ODOM]) < sum(
                1 for entry in log if entry[0] == 'play_next'):
            return  # wait for the stepped message to arrive
        name = script.pop(0)
        if name == 'rate':
            result = player.set_parameters([Parameter('rate', value=8.0)])[0]
            log.append((name, result.successful, len(sink.got[N.ODOM])))
            return
        future = clients[name].call_async(Trigger.Request())
        pending.append(future)

        def done(f, name=name) -> None:
            pending.clear()
            log.append((name, f.result().success, len(sink.got[N.ODOM])))

        future.add_done_callback(done)

    timer = caller.create_timer(0.02, step)
    watchdog = caller.create_timer(20.0, player.stop)
    stats = player.play(executor)
    timer.cancel()
    watchdog.cancel()
    assert spin_until(executor, lambda: len(sink.got[N.ODOM]) == N_ODOM, 5.0)
    names = [entry[0] for entry in log]
    assert names == ['play_next', 'play_next', 'play_next', 'is_paused', 'rate',
                     'toggle_paused']
    assert all(ok for _, ok, _ in log)
    assert [n for name, _, n in log if name in ('is_paused', 'rate')] == [3, 3]
    assert player.rate == 8.0 and not player.paused
    assert sink.data(N.ODOM) == bag_bytes(bag, N.ODOM)
    assert stats.published == {N.ODOM: N_ODOM}


def test_play_next_fails_when_not_paused(ros_context, executor, bag):
    from rclpy.parameter import Parameter

    player = Player(bag, context=ros_context)
    assert not player.play_next()
    with pytest.raises(ValueError, match='rate'):
        player.set_rate(0.0)
    result = player.set_parameters([Parameter('rate', value=-1.0)])
    assert not result[0].successful
    player.destroy_node()


def test_delay_waits_before_the_first_message(ros_context, executor, bag):
    player, sink = make_player(ros_context, executor, bag, [N.ODOM],
                               topics=[N.ODOM], rate=8.0, delay=0.4)
    started = time.monotonic()
    player.play(executor)
    assert spin_until(executor, lambda: len(sink.got[N.ODOM]) == N_ODOM, 5.0)
    assert sink.times(N.ODOM)[0] - started >= 0.4  # a lower bound: load only adds


def test_ctrl_c_during_the_delay_stops_and_a_start_offset_past_the_end_fails(bag):
    """``--delay 1000`` then SIGINT: the player ends at once (exit 0, nothing published);
    ``--start-offset`` beyond the bag's end: exit 1 with one line saying so."""
    delayed = subprocess.Popen(
        [sys.executable, '-m', 'dpf_control.tools.replay', str(bag), '--delay', '1000'],
        env=_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    past = subprocess.run(
        [sys.executable, '-m', 'dpf_control.tools.replay', str(bag), '--start-offset', '1e9'],
        env=_env(), stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    try:
        assert delayed.stderr is not None
        assert 'playing' in delayed.stderr.readline()  # the player is up, in its delay
        delayed.send_signal(signal.SIGINT)
        out, err = delayed.communicate(timeout=20)
    finally:
        if delayed.poll() is None:
            delayed.kill()
            delayed.communicate()
    assert delayed.returncode == 0, err
    assert 'published 0 messages' in out
    assert past.returncode == 1, past.stdout + past.stderr
    lines = past.stderr.strip().splitlines()
    assert len(lines) == 1 and 'start offset' in lines[0] and '0.990 s' in lines[0], lines
    assert 'Traceback' not in past.stderr

"""RecorderNode in-process and dpf_record as a process: content, discovery, time, signals."""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from dpf_control.bags import topics as tp
from dpf_control.bags.errors import BagError
from dpf_control.bags.metadata import mcap_path
from dpf_control.bags.reader import bag_info, read_messages
from dpf_control.bags.record_options import RecordOptions
from dpf_control.bags.typestore import jazzy_typestore
from dpf_control.ros.qos import qos_profile
from dpf_control.ros.recorder import RecorderNode, clock_ns
from dpf_control.ros.rosutil import message_class, spin_until

N = SimpleNamespace(**{k: v.full_name() for k, v in vars(tp).items()
                     if isinstance(v, tp.TopicSpec)})
"""The package's topics by their names in the root namespace (``N.ODOM`` = ``/odom``)."""

pytestmark = pytest.mark.ros

TIMEOUT = 5.0


def sample_messages() -> dict[str, object]:
    """One message with distinctive content for each of the package's topics."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
    from visualization_msgs.msg import Marker, MarkerArray

    odom = Odometry()
    odom.header.frame_id = 'odom'
    odom.header.stamp.sec = 12
    odom.child_frame_id = 'base_link'
    odom.pose.pose.position.x = 1.25
    odom.pose.pose.orientation.w = 1.0
    odom.pose.covariance[0] = 0.01
    odom.twist.twist.linear.x = 0.4
    joints = JointState(name=['left_wheel', 'right_wheel'], position=[0.1, 0.2])
    joints.velocity = [3.0, 3.1]
    clock = Clock()
    clock.clock.sec = 3
    torques = Float64MultiArray(data=[0.5, -0.25])
    path = Path()
    path.header.frame_id = 'odom'
    for i in range(3):
        pose = PoseStamped()
        pose.pose.position.x = float(i)
        path.poses.append(pose)
    state = Float64MultiArray(data=[1.5, 0.1])
    state.layout.dim = [MultiArrayDimension(label='t,h1', size=2, stride=2)]
    marker = Marker(ns='path', id=4, type=Marker.LINE_STRIP)
    return {
        N.ODOM: odom,
        N.JOINT_STATES: joints,
        N.CLOCK: clock,
        N.WHEEL_TORQUES: torques,
        N.PATH: path,
        N.DESIRED_SPEED: Float64(data=0.7),
        N.CONTROLLER_STATE: state,
        N.CONTROLLER_MARKERS: MarkerArray(markers=[marker]),
    }


_NODE_KEYS = ('context', 'node_name', 'namespace', 'cli_args')


def recorder_node(output, topics=None, **kwargs) -> RecorderNode:
    """A :class:`RecorderNode` of ``RecordOptions(output, topics, **options)``; ``context``,
    ``node_name``, ``namespace`` and ``cli_args`` go to the node."""
    node = {k: kwargs.pop(k) for k in _NODE_KEYS if k in kwargs}
    return RecorderNode(RecordOptions(output, None if topics is None else tuple(topics),
                                      **kwargs), **node)


def wait_matched(executor, pubs, recorder: RecorderNode) -> None:
    """Both sides matched: every publisher has a subscriber, every subscription a publisher."""
    topics = {p.topic_name for p in pubs}
    subs = [s for s in recorder.recording_subscriptions if s.topic_name in topics]
    assert spin_until(
        executor,
        lambda: (
            all(p.get_subscription_count() for p in pubs)
            and len(subs) == len(topics)
            and all(s.get_publisher_count() for s in subs)
        ),
        TIMEOUT,
    )


def test_records_package_topics_readable_by_rosbags_and_mcap(ros_context, executor, tmp_path):
    samples = sample_messages()
    pub_node = Node('publisher', context=ros_context)
    executor.add_node(pub_node)
    pubs = {
        name: pub_node.create_publisher(type(msg), name, qos_profile(name))
        for name, msg in samples.items()
    }
    pubs[N.PATH].publish(samples[N.PATH])  # latched, before the recorder exists

    recorder = recorder_node(tmp_path / 'bag', context=ros_context, time_source='wall')
    executor.add_node(recorder)
    assert set(recorder.subscribed) == set(samples)
    wait_matched(executor, list(pubs.values()), recorder)
    assert spin_until(executor, lambda: recorder.received[N.PATH] == 1, TIMEOUT)
    for name, msg in samples.items():
        if name != N.PATH:
            pubs[name].publish(msg)
    assert spin_until(executor, lambda: all(recorder.received.values()), TIMEOUT)
    summary = recorder.close()
    assert summary.dropped == 0
    assert summary.bag.message_counts == dict.fromkeys(samples, 1)

    for message in read_messages(tmp_path / 'bag'):
        original = samples[message.topic]
        assert message.msgtype == tp.topic_spec(message.topic).msgtype
        assert deserialize_message(message.data, type(original)) == original
    with mcap_path(tmp_path / 'bag').open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = {ch.topic: msg for _, ch, _, msg in reader.iter_decoded_messages()}
    assert decoded[N.ODOM].pose.pose.position.x == 1.25
    assert decoded[N.ODOM].child_frame_id == 'base_link'
    assert list(decoded[N.JOINT_STATES].name) == ['left_wheel', 'right_wheel']
    assert len(decoded[N.PATH].poses) == 3
    assert decoded[N.CONTROLLER_STATE].layout.dim[0].label == 't,h1'
    assert decoded[N.CONTROLLER_MARKERS].markers[0].id == 4
    assert bag_info(tmp_path / 'bag').topics[N.PATH].latched


def test_typestore_hashes_match_jazzy_messages(ros_context, executor):
    node = Node('hashes', context=ros_context)
    executor.add_node(node)
    for spec in tp.DEFAULT_TOPICS:
        node.create_publisher(message_class(spec.msgtype), spec.name, 1)
    store = jazzy_typestore()
    for spec in tp.DEFAULT_TOPICS:
        (info,) = node.get_publishers_info_by_topic(spec.full_name())
        assert str(info.topic_type_hash) == store.hash_rihs01(spec.msgtype), spec.msgtype


def test_forwarded_bytes_identical_and_throughput(ros_context, executor, tmp_path, capsys):
    from nav_msgs.msg import Odometry

    pub_node = Node('odom_source', context=ros_context)
    executor.add_node(pub_node)
    pub = pub_node.create_publisher(Odometry, N.ODOM, 1000)
    recorder = recorder_node(
        tmp_path / 'bag', [N.ODOM], context=ros_context, time_source='wall'
    )
    executor.add_node(recorder)
    wait_matched(executor, [pub], recorder)
    payloads = []
    for i in range(200):
        msg = Odometry()
        msg.pose.pose.position.x = float(i)
        payloads.append(serialize_message(msg))
    n, burst = 6000, 200
    started = time.perf_counter()
    for k in range(0, n, burst):
        for i in range(k, k + burst):
            pub.publish(payloads[i % len(payloads)])
        assert spin_until(executor, lambda k=k: recorder.received[N.ODOM] >= k + burst, 5)
    elapsed = time.perf_counter() - started
    summary = recorder.close()
    assert summary.bag.message_counts[N.ODOM] == n
    stamps = [m.timestamp for m in read_messages(tmp_path / 'bag')]
    assert stamps == sorted(stamps)
    data = [m.data for m in read_messages(tmp_path / 'bag')]
    assert data == [payloads[i % len(payloads)] for i in range(n)]
    with capsys.disabled():
        print(f'\nrecorder in-process: {n / elapsed:,.0f} Odometry/s published+recorded')


def test_in_process_tap_records_what_a_subscription_records(ros_context, executor, tmp_path):
    """Simulator and controller tapped into one recorder, a second one subscribed over DDS:
    both bags hold the same messages, byte for byte, and the tap misses none."""
    from nav_msgs.msg import Path as PathMsg
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from dpf_control.core.paths.geometry import Line
    from dpf_control.core.paths.path import GeometricPath
    from dpf_control.ros.controller_node import ControllerNode
    from dpf_control.ros.path_message import to_message
    from dpf_control.ros.qos import LATCHED
    from dpf_control.ros.runner import IN_PROCESS
    from dpf_control.ros.simulator_node import SimulatorNode

    tapped = recorder_node(tmp_path / 'tap', context=ros_context, in_process=IN_PROCESS,
                          node_name='tapped')
    subscribed = recorder_node(tmp_path / 'dds', context=ros_context, node_name='subscribed')
    sim = SimulatorNode(context=ros_context, tap=tapped.record, parameter_overrides=[
        Parameter('mode', value='lockstep'), Parameter('stop_time', value=0.5),
        Parameter('initial_pose', value=[0.0, 0.3, 0.0])])
    ctl = ControllerNode(context=ros_context, tap=tapped.record,
                         parameter_overrides=[Parameter('state_decimation', value=5)])
    driver = Node('driver', context=ros_context)
    for node in (tapped, subscribed, sim, ctl, driver):
        executor.add_node(node)
    subs = tapped.recording_subscriptions
    assert subs and not {s.topic_name for s in subs} & set(tapped.in_process)
    path_pub = driver.create_publisher(PathMsg, N.PATH, LATCHED)
    speed_pub = driver.create_publisher(Float64, N.DESIRED_SPEED, 10)
    wait_matched(executor, [p for p in (*sim.publishers, *ctl.publishers)
                            if p.topic_name in tapped.in_process], subscribed)
    # the two recorders, the controller and its input watcher (a best-effort reader)
    assert spin_until(executor, lambda: speed_pub.get_subscription_count() == 4, TIMEOUT)
    speed_pub.publish(Float64(data=0.5))
    path_pub.publish(to_message(GeometricPath([Line((0.0, 0.0), (5.0, 0.0))]), 'odom', None))
    assert spin_until(executor, lambda: sim.stopped, TIMEOUT)
    # no callback runs between this check and the closes: both bags get these counts
    assert spin_until(executor, lambda: subscribed.received == tapped.received, TIMEOUT)
    bags = [tmp_path / 'tap', tmp_path / 'dds']
    got = [r.close() for r in (tapped, subscribed)]
    assert got[0].bag.message_counts == got[1].bag.message_counts
    counts = got[0].bag.message_counts
    assert counts[N.WHEEL_TORQUES] >= ctl.steps >= 50   # and re-answers of re-sends
    assert counts[N.CONTROLLER_STATE] == ctl.steps // 5
    assert counts[N.CONTROLLER_MARKERS] == 1
    assert counts[N.ODOM] >= 51 and counts[N.DESIRED_SPEED] == 1
    for spec in tp.DEFAULT_TOPICS:
        tap_data, dds_data = ([m.data for m in read_messages(b, [spec.full_name()])] for b in bags)
        assert tap_data == dds_data, spec.full_name()  # typed ones too: the bytes published
    # sim time stamps: each /clock message carries its own time in both
    for bag in bags:
        assert [m.timestamp for m in read_messages(bag, [N.CLOCK])] == [
            clock_ns(m.data) for m in read_messages(bag, [N.CLOCK])]


def test_in_process_topics_must_be_known_and_batch_positive(ros_context, tmp_path):
    with pytest.raises(ValueError, match='/nope'):
        recorder_node(tmp_path / 'bag', context=ros_context, in_process=['/odom', '/nope'])
    with pytest.raises(ValueError, match='batch must be at least 1'):
        recorder_node(tmp_path / 'bag', context=ros_context, batch=0)
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize('all_topics', [False, True])
def test_discovers_topic_appearing_later_with_its_qos(ros_context, executor, tmp_path, all_topics):
    from std_msgs.msg import Float64, String

    recorder = recorder_node(
        tmp_path / 'bag',
        None if all_topics else ['/late', '/lossy', '/early'],
        all_topics=all_topics,
        discovery_period=0.1,
        context=ros_context,
    )
    executor.add_node(recorder)
    early = Node('early', context=ros_context)
    executor.add_node(early)
    early.create_publisher(Float64, '/early', 10)
    # a topic that appeared is discovered; the ones not published yet are not subscribed
    assert spin_until(executor, lambda: '/early' in recorder.subscribed, TIMEOUT)
    assert '/late' not in recorder.subscribed
    late = Node('late', context=ros_context)
    executor.add_node(late)
    pub = late.create_publisher(Float64, '/late', 10)
    best_effort = late.create_publisher(
        String, '/lossy', QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    assert spin_until(executor, lambda: {'/late', '/lossy'} <= set(recorder.subscribed), TIMEOUT)
    wait_matched(executor, [pub, best_effort], recorder)
    payloads = [serialize_message(Float64(data=x)) for x in (1.0, 2.0, 3.0)]
    for data in payloads:
        pub.publish(data)
    best_effort.publish(String(data='x'))
    assert spin_until(executor, lambda: recorder.received['/late'] == 3, TIMEOUT)
    spin_until(executor, lambda: recorder.received['/lossy'] == 1, 1.0)
    recorder.close()
    bag = tmp_path / 'bag'
    assert [m.data for m in read_messages(bag, ['/late'])] == payloads
    info = bag_info(bag)
    assert info.topics['/lossy'].msgtype == 'std_msgs/msg/String'
    assert info.topics['/lossy'].qos[0].reliability.name == 'BEST_EFFORT'


def _publish_and_wait(executor, recorder, pub, msg, topic):
    before = recorder.received.get(topic, 0)
    pub.publish(msg)
    assert spin_until(executor, lambda: recorder.received[topic] == before + 1, TIMEOUT)


def test_sim_time_stamps_held_until_first_clock_and_monotonic(ros_context, executor, tmp_path):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    def clock(sec: float) -> Clock:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = int(sec), round((sec % 1) * 1e9)
        return msg

    node = Node('sim', context=ros_context)
    executor.add_node(node)
    clock_pub = node.create_publisher(Clock, N.CLOCK, 10)
    speed_pub = node.create_publisher(Float64, N.DESIRED_SPEED, 10)
    recorder = recorder_node(
        tmp_path / 'bag', [N.CLOCK, N.DESIRED_SPEED], context=ros_context
    )
    executor.add_node(recorder)
    assert recorder.time_source == 'sim'
    wait_matched(executor, [clock_pub, speed_pub], recorder)
    sequence = [
        (speed_pub, Float64(data=1.0)),  # before any clock: held, stamped 5.0
        (clock_pub, clock(5.0)),
        (speed_pub, Float64(data=2.0)),
        (clock_pub, clock(5.25)),
        (speed_pub, Float64(data=3.0)),
        (clock_pub, clock(4.0)),  # clock jumps back: stamps stay at 5.25
        (speed_pub, Float64(data=4.0)),
    ]
    for pub, msg in sequence:
        _publish_and_wait(executor, recorder, pub, msg, pub.topic_name)
    recorder.close()
    got = [(m.topic, m.timestamp) for m in read_messages(tmp_path / 'bag')]
    assert got == [
        (N.DESIRED_SPEED, 5_000_000_000),
        (N.CLOCK, 5_000_000_000),
        (N.DESIRED_SPEED, 5_000_000_000),
        (N.CLOCK, 5_250_000_000),
        (N.DESIRED_SPEED, 5_250_000_000),
        (N.CLOCK, 5_250_000_000),
        (N.DESIRED_SPEED, 5_250_000_000),
    ]


@pytest.mark.parametrize('batch', [1, 3, 256])
def test_tapped_and_subscribed_messages_keep_arrival_order(ros_context, executor, tmp_path,
                                                           batch):
    """Clocks handed over in process and speeds from a subscription, interleaved: each speed
    is stamped with the clock handed over last, whatever the batch size."""
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    node = Node('speeds', context=ros_context)
    executor.add_node(node)
    speed_pub = node.create_publisher(Float64, N.DESIRED_SPEED, 10)
    recorder = recorder_node(tmp_path / 'bag', [N.DESIRED_SPEED], context=ros_context,
                            in_process=[N.CLOCK], batch=batch)
    executor.add_node(recorder)
    wait_matched(executor, [speed_pub], recorder)
    expected = []
    for k in range(1, 6):
        for j in range(k):  # k clocks, then one speed
            t = 1_000_000_000 * k + j
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(t, 1_000_000_000)
            recorder.record(N.CLOCK, serialize_message(msg))
            recorder.record(N.DESIRED_SPEED, b'not recorded: not in process')
            expected.append((N.CLOCK, t))
        _publish_and_wait(executor, recorder, speed_pub, Float64(data=float(k)),
                          N.DESIRED_SPEED)
        expected.append((N.DESIRED_SPEED, t))
    summary = recorder.close()
    assert summary.received == {N.CLOCK: 15, N.DESIRED_SPEED: 5}
    assert [(m.topic, m.timestamp) for m in read_messages(tmp_path / 'bag')] == expected


def test_auto_falls_back_to_wall_time_without_clock(ros_context, executor, tmp_path):
    from std_msgs.msg import Float64

    node = Node('noclock', context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(Float64, N.DESIRED_SPEED, 10)
    recorder = recorder_node(
        tmp_path / 'bag', clock_wait=0.3, discovery_period=0.1, context=ros_context
    )
    executor.add_node(recorder)
    wait_matched(executor, [pub], recorder)
    before = time.time_ns()
    _publish_and_wait(executor, recorder, pub, Float64(data=1.0), N.DESIRED_SPEED)
    assert spin_until(executor, lambda: recorder.time_source == 'wall', 2.0)
    _publish_and_wait(executor, recorder, pub, Float64(data=2.0), N.DESIRED_SPEED)
    after = time.time_ns()
    recorder.close()
    stamps = [m.timestamp for m in read_messages(tmp_path / 'bag')]
    assert len(stamps) == 2 and before <= stamps[0] <= stamps[1] <= after


def test_sim_time_without_recording_clock(ros_context, executor, tmp_path):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    node = Node('sim2', context=ros_context)
    executor.add_node(node)
    clock_pub = node.create_publisher(Clock, N.CLOCK, 10)
    pub = node.create_publisher(Float64, N.DESIRED_SPEED, 10)
    recorder = recorder_node(
        tmp_path / 'bag', [N.DESIRED_SPEED], time_source='sim', context=ros_context
    )
    executor.add_node(recorder)
    assert spin_until(executor, lambda: clock_pub.get_subscription_count() == 1, TIMEOUT)
    wait_matched(executor, [pub], recorder)
    msg = Clock()
    msg.clock.sec = 7
    clock_pub.publish(msg)
    assert spin_until(executor, lambda: recorder.clocks_read == 1, TIMEOUT)
    _publish_and_wait(executor, recorder, pub, Float64(data=1.0), N.DESIRED_SPEED)
    recorder.close()
    assert [(m.topic, m.timestamp) for m in read_messages(tmp_path / 'bag')] == [
        (N.DESIRED_SPEED, 7_000_000_000)
    ]


def test_clock_ns_parses_both_byte_orders():
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 12, 345
    assert clock_ns(serialize_message(msg)) == 12_000_000_345
    big_endian = b'\x00\x00\x00\x00' + (12).to_bytes(4, 'big') + (345).to_bytes(4, 'big')
    assert clock_ns(big_endian) == 12_000_000_345


# --- dpf_record as a process ----------------------------------------------------------------


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = os.environ['ROS_DOMAIN_ID']  # the conftest's DOMAIN_ID
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _start_recorder(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, '-m', 'dpf_control.tools.record', *args],
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _speed_publisher(ros_context, executor, proc):
    from std_msgs.msg import Float64

    node = Node('speed_source', context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(Float64, N.DESIRED_SPEED, 100)
    matched = spin_until(executor, lambda: pub.get_subscription_count() > 0, 8.0)
    if not matched:
        proc.kill()
        pytest.fail(f'recorder never subscribed: {proc.communicate()[1][-2000:]}')
    return pub, lambda i: serialize_message(Float64(data=float(i)))


def _on_disk(bag: Path, topic: str = N.DESIRED_SPEED) -> list[float]:
    """The Float64 values of ``topic`` that a running recorder has written to its file so far
    (the complete records; the one being written is left out)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    from std_msgs.msg import Float64

    try:
        path = mcap_path(bag)
    except BagError:
        return []  # not created yet
    channels: dict[int, str] = {}
    values = []
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message) and channels.get(record.channel_id) == topic:
                    values.append(deserialize_message(record.data, Float64).data)
        except (McapError, EOFError, ValueError):
            pass  # the end of what is written
    return values


def _values(bag: Path) -> list[float]:
    return [
        deserialize_message(m.data, message_class(tp.DESIRED_SPEED.msgtype)).data
        for m in read_messages(bag, [N.DESIRED_SPEED])
    ]


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_closes_bag_cleanly(ros_context, executor, tmp_path, signum):
    bag = tmp_path / 'bag'
    proc = _start_recorder('-o', str(bag), '--wall-time')
    pub, payload = _speed_publisher(ros_context, executor, proc)
    n = 100
    for i in range(n):
        pub.publish(payload(i))
    # the recorder took the last message (its flush timer wrote it)
    assert spin_until(executor, lambda: _on_disk(bag)[-1:] == [float(n - 1)], 10.0)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert f'bag: {bag}' in out and 'dropped 0' in out
    assert (bag / 'metadata.yaml').is_file()
    values = _values(bag)
    assert values == [float(i) for i in range(n - len(values), n)]  # contiguous to the end
    assert len(values) >= n - 2  # at most a first message lost to discovery
    assert re.search(rf'^\s+{N.DESIRED_SPEED}\s+{len(values)}$', out, re.MULTILINE)


def test_sigkill_then_recover(ros_context, executor, tmp_path):
    bag = tmp_path / 'bag'
    proc = _start_recorder(
        '-o', str(bag), '--wall-time', '--flush-interval', '0.2', '--chunk-size', '4096'
    )
    pub, payload = _speed_publisher(ros_context, executor, proc)
    flushed, extra = 100, 50
    for i in range(flushed):
        pub.publish(payload(i))
    # the recorder's flush timer wrote the chunk with the last of them
    assert spin_until(executor, lambda: _on_disk(bag)[-1:] == [float(flushed - 1)], 10.0)
    for i in range(flushed, flushed + extra):
        pub.publish(payload(i))
    proc.kill()
    proc.communicate(timeout=10)
    assert not (bag / 'metadata.yaml').exists()

    done = subprocess.run(
        [sys.executable, '-m', 'dpf_control.tools.record', '--recover', str(bag)],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert done.returncode == 0, done.stderr
    assert 'recovered' in done.stdout
    values = _values(bag)
    first = int(values[0])
    assert first <= 2
    assert values == [float(i) for i in range(first, first + len(values))]
    assert values[-1] >= flushed - 1  # everything before the last flush survived
    assert (bag / 'bag.mcap.damaged').is_file()


def test_sigkill_of_a_split_compressed_recording_then_recover_and_info(ros_context, executor,
                                                                        tmp_path):
    """Killed after a split: every file is kept (the complete ones as they were), the bag stays
    split and compressed, and ``dpf_bag info`` reads it (before: the last file was left at 0
    bytes and recover and info refused the whole bag)."""
    from mcap.reader import make_reader as mcap_reader
    from std_msgs.msg import Float64MultiArray

    bag = tmp_path / 'bag'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'dpf_control.tools.bag', 'record', '-o', str(bag), '--wall-time',
         '--compression', 'zstd', '--max-bag-size', '64k', '--flush-interval', '0.2',
         '--chunk-size', '16k', N.WHEEL_TORQUES], env=_env(), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    node = Node('torque_source', context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(Float64MultiArray, N.WHEEL_TORQUES, 1000)
    if not spin_until(executor, lambda: pub.get_subscription_count() > 0, 8.0):
        proc.kill()
        pytest.fail(f'recorder never subscribed: {proc.communicate()[1][-2000:]}')
    rng = random.Random(5)
    sent = 0

    def files() -> list[Path]:
        return sorted(bag.glob('bag_*.mcap'), key=lambda f: int(f.stem.rpartition('_')[2]))

    while len(files()) < 4 and sent < 5000:  # until a fourth file has started
        for _ in range(20):
            pub.publish(Float64MultiArray(data=[float(sent)] + [rng.random() for _ in range(99)]))
            sent += 1
        spin_until(executor, lambda: False, 0.02)
    proc.kill()
    proc.communicate(timeout=10)
    complete = {f.name: f.read_bytes() for f in files()[:-1]}
    last = files()[-1].name
    assert len(complete) >= 3
    run = [sys.executable, '-m', 'dpf_control.tools.bag']
    done = subprocess.run([*run, 'recover', str(bag)], env=_env(), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    info = subprocess.run([*run, 'info', str(bag)], env=_env(), capture_output=True,
                          text=True, timeout=60)
    assert info.returncode == 0, info.stdout + info.stderr
    for name, raw in complete.items():
        assert (bag / name).read_bytes() == raw  # kept as they were
    assert {p.name for p in bag.glob('*.damaged')} <= {last + '.damaged'}  # only the last
    for file in files():
        with file.open('rb') as stream:
            summary = mcap_reader(stream, validate_crcs=True).get_summary()
        assert {c.compression for c in summary.chunk_indexes} <= {'zstd'}
    values = [deserialize_message(m.data, Float64MultiArray).data[0] for m in read_messages(bag)]
    first = int(values[0])
    assert values == [float(i) for i in range(first, first + len(values))]
    assert sent - values[-1] <= 16 * 1024 // 800 + 60  # one open chunk, the last take, flight


# --- selection, QoS overrides, compression and splitting, failures ----------------------------

def test_regex_exclude_and_relative_names(ros_context, executor, tmp_path):
    from std_msgs.msg import Float64

    recorder = recorder_node(tmp_path / 'bag', ['extra', '/never'],
                            regex='^/(odom|joint_states|r1/.*)$',
                            exclude='^/r1/secret', discovery_period=0.1, time_source='wall',
                            context=ros_context)
    executor.add_node(recorder)
    assert set(recorder.subscribed) == {N.ODOM, N.JOINT_STATES}  # package topics
    node = Node('pubs', context=ros_context)
    executor.add_node(node)
    pubs = {name: node.create_publisher(Float64, name, 10)
            for name in ('/extra', '/r1/speed', '/r1/secret', '/other')}
    assert spin_until(executor, lambda: {'/extra', '/r1/speed'} <= set(recorder.subscribed),
                      TIMEOUT)
    # once the recorder sees the unwanted topics, a topic appearing later is discovered by a
    # graph check that had them in view
    assert spin_until(executor, lambda: {'/r1/secret', '/other'} <= {
        name for name, _ in recorder.get_topic_names_and_types()}, TIMEOUT)
    pubs['/r1/marker'] = node.create_publisher(Float64, '/r1/marker', 10)
    assert spin_until(executor, lambda: '/r1/marker' in recorder.subscribed, TIMEOUT)
    assert '/r1/secret' not in recorder.subscribed and '/other' not in recorder.subscribed
    assert recorder.missing == ['/never']  # requested, never published: reported
    recorder.close()
    assert set(bag_info(tmp_path / 'bag').topics) == {
        N.ODOM, N.JOINT_STATES, '/extra', '/r1/speed', '/r1/marker'}
    del pubs


def test_qos_overrides_file(ros_context, executor, tmp_path):
    from dpf_control.bags.record_options import load_qos_overrides

    file = tmp_path / 'qos.yaml'
    file.write_text('/odom:\n  reliability: best_effort\n  history: keep_last\n  depth: 7\n'
                    '  deadline: {sec: 0, nsec: 0}\n')
    overrides = load_qos_overrides(file)
    assert overrides['/odom'].reliable is False and overrides['/odom'].depth == 7
    recorder = recorder_node(tmp_path / 'bag', [N.ODOM], qos_overrides=overrides,
                            context=ros_context)
    (sub,) = [s for s in recorder.recording_subscriptions if s.topic_name == N.ODOM]
    assert sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert sub.qos_profile.depth == 7
    recorder.close()
    recorder.destroy_node()
    assert bag_info(tmp_path / 'bag').topics[N.ODOM].qos[0].reliability.name == \
        'BEST_EFFORT'
    for text, needle in (('[1, 2]', 'mapping'), ('/odom: {reliability: sometimes}', 'reliability'),
                         ('/odom: {depth: -1}', 'depth'), ('/odom: {colour: red}', 'unknown')):
        file.write_text(text)
        with pytest.raises(ValueError, match=needle):
            load_qos_overrides(file)


def test_compressed_split_recording_with_its_time_base(ros_context, executor, tmp_path):
    from std_msgs.msg import Float64MultiArray

    bag = tmp_path / 'bag'
    recorder = recorder_node(bag, [N.WHEEL_TORQUES], time_source='wall',
                             compression='lz4', max_bag_size=64 * 1024, chunk_size=4096,
                             context=ros_context)
    executor.add_node(recorder)
    node = Node('torques', context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(Float64MultiArray, N.WHEEL_TORQUES,
                                qos_profile(tp.WHEEL_TORQUES))
    wait_matched(executor, [pub], recorder)
    rng = random.Random(4)
    for i in range(300):  # 800 B each, random (lz4 cannot shrink them): ~240 kB, 3 files or more
        pub.publish(Float64MultiArray(data=[float(i)] + [rng.random() for _ in range(99)]))
        assert spin_until(executor, lambda i=i: recorder.received[N.WHEEL_TORQUES] == i + 1,
                          TIMEOUT)
    summary = recorder.close()
    assert summary.bag.message_counts == {N.WHEEL_TORQUES: 300}
    assert summary.lost == {} and summary.dropped == 0
    assert len(list(bag.glob('bag_*.mcap'))) >= 3
    values = [deserialize_message(m.data, Float64MultiArray).data[0] for m in read_messages(bag)]
    assert values == [float(i) for i in range(300)]
    from dpf_control.bags.bag_summary import describe_bag

    desc = describe_bag(bag)
    assert desc.compression == 'lz4' and desc.time_source == 'wall'
    wall = desc.wall_range()
    assert wall is not None and wall[0] <= wall[1] and wall[0] > 1.6e18


class _FullDisk:
    """A file object that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, inner, room: int) -> None:
        self.inner, self.room = inner, room

    def write(self, data) -> int:
        if len(data) > self.room:
            import errno

            raise OSError(errno.ENOSPC, 'No space left on device')
        self.room -= len(data)
        return self.inner.write(data)

    def flush(self) -> None:
        self.inner.flush()

    def close(self) -> None:
        self.inner.close()


def test_full_disk_stops_the_recording_with_one_error(ros_context, executor, tmp_path):
    from std_msgs.msg import Float64

    from dpf_control.bags.errors import BagError
    from dpf_control.bags.recovery import recover_bag

    bag = tmp_path / 'bag'
    recorder = recorder_node(bag, [N.DESIRED_SPEED], time_source='wall', chunk_size=256,
                            context=ros_context)
    executor.add_node(recorder)
    writer = recorder.bag._file
    writer._file = _FullDisk(writer._file, room=2000)
    node = Node('speed', context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(Float64, N.DESIRED_SPEED, qos_profile(tp.DESIRED_SPEED))
    wait_matched(executor, [pub], recorder)
    for i in range(400):
        pub.publish(Float64(data=float(i)))
        assert spin_until(executor, lambda i=i: recorder.failure is not None
                          or recorder.received[N.DESIRED_SPEED] == i + 1, TIMEOUT)
        if recorder.failure is not None:
            break
    assert spin_until(executor, lambda: recorder.failure is not None, TIMEOUT)
    assert 'No space left on device' in str(recorder.failure)
    with pytest.raises(BagError, match=r'No space left on device.*not written.*recover'):
        recorder.close()
    assert writer._file.inner.closed  # the file is closed, nothing more written
    result = recover_bag(bag, output=tmp_path / 'rescued')
    values = [deserialize_message(m.data, Float64).data for m in read_messages(result.path)]
    assert values == [float(i) for i in range(len(values))] and values


def test_ros_args_namespace_applies_to_relative_topics(ros_context, executor, tmp_path):
    """``dpf_record speed --ros-args -r __ns:=/r1`` records /r1/speed, as ros2 run would."""
    from std_msgs.msg import Float64

    bag = tmp_path / 'bag'
    proc = _start_recorder('speed', '-o', str(bag), '--wall-time', '--ros-args', '-r',
                           '__ns:=/r1')
    node = Node('r1_source', context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(Float64, '/r1/speed', 100)
    if not spin_until(executor, lambda: pub.get_subscription_count() > 0, 8.0):
        proc.kill()
        pytest.fail(f'recorder never subscribed: {proc.communicate()[1][-2000:]}')
    for i in range(5):
        pub.publish(Float64(data=float(i)))
    assert spin_until(executor, lambda: _on_disk(bag, '/r1/speed')[-1:] == [4.0], 10.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert set(bag_info(bag).topics) == {'/r1/speed'}
    assert [deserialize_message(m.data, Float64).data for m in read_messages(bag)] == [
        0.0, 1.0, 2.0, 3.0, 4.0]


# --- what the middleware loses, and one time base -------------------------------------------

def test_messages_lost_before_reception_are_counted(ros_context, executor, tmp_path):
    """A recorder that falls behind loses messages in its subscription's history: counted from
    the publisher's sequence numbers, reported in the summary (dropped stays what it is)."""
    from std_msgs.msg import Float64

    recorder = recorder_node(tmp_path / 'bag', [N.DESIRED_SPEED], time_source='wall', depth=10,
                             context=ros_context)
    executor.add_node(recorder)
    node = Node('burst', context=ros_context)
    executor.add_node(node)
    pub = node.create_publisher(Float64, N.DESIRED_SPEED, 1000)
    wait_matched(executor, [pub], recorder)
    for i in range(5):
        pub.publish(Float64(data=float(i)))
    assert spin_until(executor, lambda: recorder.received[N.DESIRED_SPEED] == 5, TIMEOUT)
    for i in range(5, 505):  # without spinning: the history (depth 10) keeps the last 10
        pub.publish(Float64(data=float(i)))
    assert spin_until(executor, lambda: recorder.received[N.DESIRED_SPEED] == 15, TIMEOUT)
    summary = recorder.close()
    assert summary.dropped == 0 and summary.written_count == 15
    assert summary.lost == {N.DESIRED_SPEED: 490} and summary.lost_count == 490
    values = [deserialize_message(m.data, Float64).data for m in read_messages(tmp_path / 'bag')]
    assert values == [float(i) for i in (*range(5), *range(495, 505))]


def test_the_summary_reports_losses_and_fails(capsys):
    from dpf_control.bags.writer import BagSummary
    from dpf_control.ros.recorder import RecordSummary
    from dpf_control.tools.record import report

    bag = BagSummary(Path('b'), {'/odom': 843}, 0, 10**9)
    lossy = RecordSummary(bag, {'/odom': 843}, 'sim', {'/odom': 11157})
    assert report(lossy, 12.0, [], 'dpf_record') == 1
    out = capsys.readouterr().out
    assert 'dropped 0 of 843 received' in out and 'lost 11157 messages before reception' in out
    clean = RecordSummary(bag, {'/odom': 843}, 'sim', {})
    assert report(clean, 12.0, [], 'dpf_record') == 0
    assert 'lost 0 messages' in capsys.readouterr().out


def test_two_clocks_on_the_graph_give_wall_time_not_a_mix(ros_context, executor, tmp_path):
    """Two simulators (two robots) publish the one /clock: a recording cannot tell their
    clocks apart, so it stamps in wall time and leaves /clock out; one clock is kept."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    clocks = []
    for ns, offset in (('/r1', 0), ('/r2', 6_500_000_000)):
        node = Node('dpf_simulator', namespace=ns, context=ros_context)
        executor.add_node(node)
        clocks.append((node.create_publisher(Clock, '/clock', 10), offset))
    speed_node = Node('speed', namespace='/r1', context=ros_context)
    executor.add_node(speed_node)
    speed = speed_node.create_publisher(Float64, 'desired_speed', 10)
    recorder = recorder_node(tmp_path / 'bag', context=ros_context, namespace='/r1',
                             discovery_period=0.1)
    executor.add_node(recorder)
    assert spin_until(executor, lambda: speed.get_subscription_count() > 0, TIMEOUT)

    def tick(k: int) -> None:
        for pub, offset in clocks:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(offset + k * 10_000_000, 10**9)
            pub.publish(msg)
        speed.publish(Float64(data=float(k)))

    k = 0
    while recorder.time_source == 'sim' and k < 300:
        tick(k)
        k += 1
        spin_until(executor, lambda k=k: recorder.received['/r1/desired_speed'] >= k, TIMEOUT)
    for j in range(k, k + 5):
        tick(j)
    assert spin_until(executor, lambda: recorder.received['/r1/desired_speed'] == k + 5, TIMEOUT)
    summary = recorder.close()
    assert summary.time_source == 'wall'
    info = bag_info(tmp_path / 'bag')
    stamps = [m.timestamp for m in read_messages(tmp_path / 'bag', ['/r1/desired_speed'])]
    assert len(stamps) == k + 5 and stamps[0] > 1.6e18  # wall time, all kept
    assert info.topics.get(N.CLOCK) is None or info.topics[N.CLOCK].message_count <= 2 * k

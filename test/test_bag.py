"""dpf_control.bags writer, reader and recovery: write, read back (rosbags and mcap), chunking,
recovery. No ROS graph."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from dpf_control.bags import topics as tp
from dpf_control.bags.bag_qos import make_qos
from dpf_control.bags.errors import BagError
from dpf_control.bags.metadata import mcap_path
from dpf_control.bags.reader import bag_info, bag_topics, read_deserialized, read_messages
from dpf_control.bags.recovery import recover_bag
from dpf_control.bags.typestore import jazzy_typestore
from dpf_control.bags.writer import BagRecorder

N = SimpleNamespace(**{k: v.full_name() for k, v in vars(tp).items()
                     if isinstance(v, tp.TopicSpec)})
"""The package's topics by their names in the root namespace (``N.ODOM`` = ``/odom``)."""

STORE = jazzy_typestore()


def odom_bytes(i: int) -> bytes:
    """A serialized Odometry with distinct content per ``i`` (rosbags serialiser)."""
    types = STORE.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=i // 100, nanosec=(i % 100) * 10**7),
        frame_id='odom',
    )
    msg = STORE.types['nav_msgs/msg/Odometry'](
        header=header,
        child_frame_id='base_link',
        pose=types['geometry_msgs/msg/PoseWithCovariance'](
            pose=types['geometry_msgs/msg/Pose'](
                position=types['geometry_msgs/msg/Point'](x=float(i), y=-0.5 * i, z=0.0),
                orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            covariance=np.arange(36, dtype=float) * i,
        ),
        twist=types['geometry_msgs/msg/TwistWithCovariance'](
            twist=types['geometry_msgs/msg/Twist'](
                linear=types['geometry_msgs/msg/Vector3'](x=0.1 * i, y=0.0, z=0.0),
                angular=types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.01 * i),
            ),
            covariance=np.zeros(36),
        ),
    )
    return bytes(STORE.serialize_cdr(msg, 'nav_msgs/msg/Odometry'))


def speed_bytes(value: float) -> bytes:
    """A serialized std_msgs/Float64."""
    msg = STORE.types['std_msgs/msg/Float64'](data=value)
    return bytes(STORE.serialize_cdr(msg, 'std_msgs/msg/Float64'))


def write_bag(path: Path, n: int = 200, **kwargs: object) -> list[tuple[str, int, bytes]]:
    """A bag with ``n`` Odometry at 10 ms and every 10th a Float64; returns what was written."""
    written = []
    with BagRecorder(path, **kwargs) as rec:  # type: ignore[arg-type]
        rec.add_topic(N.ODOM, tp.ODOM.msgtype, qos=[make_qos()])
        rec.add_topic(N.DESIRED_SPEED, tp.DESIRED_SPEED.msgtype, qos=[make_qos()])
        rec.add_topic(N.PATH, tp.PATH.msgtype, qos=[make_qos(transient_local=True, depth=1)])
        for i in range(n):
            t = 1_000_000_000 + i * 10_000_000
            data = odom_bytes(i)
            rec.write(N.ODOM, t, data)
            written.append((N.ODOM, t, data))
            if i % 10 == 0:
                data = speed_bytes(0.1 * i)
                rec.write(N.DESIRED_SPEED, t, data)
                written.append((N.DESIRED_SPEED, t, data))
    return written


def test_round_trip_rosbags(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    written = write_bag(bag)
    assert sorted(p.name for p in bag.iterdir()) == ['bag.mcap', 'metadata.yaml']
    read = [(m.topic, m.timestamp, m.data) for m in read_messages(bag)]
    assert read == written
    info = bag_info(bag)
    assert info.message_count == len(written)
    assert info.start_ns == 1_000_000_000
    assert info.duration_ns == 199 * 10_000_000
    assert info.topics[N.ODOM].message_count == 200
    assert info.topics[N.PATH].message_count == 0
    assert info.topics[N.PATH].latched
    assert not info.topics[N.ODOM].latched
    assert bag_topics(bag) == {
        N.ODOM: tp.ODOM.msgtype,
        N.DESIRED_SPEED: tp.DESIRED_SPEED.msgtype,
        N.PATH: tp.PATH.msgtype,
    }


def _read_with_rosbags(bag: Path) -> tuple[list[tuple], list[tuple]]:
    """Connections (topic, type, hash, definition, QoS, count) and messages, read by rosbags."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        conns = sorted((c.topic, c.msgtype, c.digest, c.msgdef.data,
                        tuple(c.ext.offered_qos_profiles),
                        c.msgcount) for c in reader.connections)
        messages = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    return conns, messages


def test_bag_reads_as_the_rosbags_writer_bag(tmp_path: Path) -> None:
    """rosbags reads the same connections (definitions, hashes, QoS) and messages from our bag
    as from the same messages written by its own Writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ours = tmp_path / 'ours'
    written = write_bag(ours, n=300, chunk_size=4096, flush_interval=0.0)
    theirs = tmp_path / 'theirs'
    with Writer(theirs, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {
            spec.full_name(): writer.add_connection(
                spec.full_name(), spec.msgtype, typestore=STORE, offered_qos_profiles=[qos])
            for spec, qos in ((tp.ODOM, make_qos()), (tp.DESIRED_SPEED, make_qos()),
                              (tp.PATH, make_qos(transient_local=True, depth=1)))
        }
        for topic, t, data in written:
            writer.write(conns[topic], t, data)
    assert _read_with_rosbags(ours) == _read_with_rosbags(theirs)
    assert _read_with_rosbags(ours)[1] == written


def test_deserialized_and_filters(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, n=50)
    speeds = list(read_deserialized(bag, [N.DESIRED_SPEED]))
    assert [round(m.msg.data, 9) for m in speeds] == [0.0, 1.0, 2.0, 3.0, 4.0]
    odom = list(read_deserialized(bag, {N.ODOM}, start=1_100_000_000, stop=1_200_000_000))
    assert [m.msg.pose.pose.position.x for m in odom] == [float(i) for i in range(10, 20)]
    assert odom[3].msg.header.frame_id == 'odom'
    assert list(read_messages(bag, ['/absent'])) == []


def test_mcap_library_decodes(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, n=30)
    with mcap_path(bag).open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 33
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas[tp.ODOM.msgtype].encoding == 'ros2msg'
        decoded = list(reader.iter_decoded_messages(topics=[N.ODOM]))
    assert [d.pose.pose.position.x for _, _, _, d in decoded] == [float(i) for i in range(30)]
    assert decoded[7][3].child_frame_id == 'base_link'
    assert decoded[7][2].log_time == 1_070_000_000


def test_small_chunks_are_flushed(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, n=300, chunk_size=8 * 1024)
    with mcap_path(bag).open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert len(summary.chunk_indexes) >= 300 * 700 // (8 * 1024)


def test_add_topic_errors(tmp_path: Path) -> None:
    with BagRecorder(tmp_path / 'bag') as rec:
        rec.add_topic('/a', 'std_msgs/msg/Float64')
        with pytest.raises(BagError, match='already'):
            rec.add_topic('/a', 'std_msgs/msg/Float64')
        with pytest.raises(BagError, match='typestore'):
            rec.add_topic('/b', 'no_pkg/msg/Nothing')
        with pytest.raises(BagError, match='not added'):
            rec.write('/c', 0, b'')
    with pytest.raises(BagError, match='exists'):
        BagRecorder(tmp_path / 'bag').open()


def test_unreadable_bag_points_to_recover(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='--recover'):
        bag_info(bag)


def _crash_copy(rec: BagRecorder, dest: Path) -> Path:
    """What a SIGKILL leaves: the bag directory as it is on disk right now (no metadata)."""
    dest.mkdir()
    shutil.copyfile(mcap_path(rec.path), dest / f'{dest.name}.mcap')
    return dest


def test_recover_after_kill_keeps_flushed_messages(tmp_path: Path) -> None:
    rec = BagRecorder(tmp_path / 'live', chunk_size=4096, flush_interval=0.0)
    rec.open()
    rec.add_topic(N.ODOM, tp.ODOM.msgtype, qos=[make_qos()])
    rec.add_topic(N.PATH, tp.PATH.msgtype, qos=[make_qos(transient_local=True, depth=1)])
    for i in range(100):
        rec.write(N.ODOM, i, odom_bytes(i))
    rec.flush()
    for i in range(100, 103):  # in the open chunk: lost on a kill
        rec.write(N.ODOM, i, odom_bytes(i))
    crashed = _crash_copy(rec, tmp_path / 'crashed')
    rec.close()

    result = recover_bag(crashed)
    assert result.rebuilt and result.path == crashed
    assert result.message_counts[N.ODOM] == 100
    assert result.backups == (crashed / 'crashed.mcap.damaged',)
    data = [m.data for m in read_messages(crashed)]
    assert data == [odom_bytes(i) for i in range(100)]
    info = bag_info(crashed)
    assert info.topics[N.ODOM].qos == (make_qos(),)
    assert N.PATH in info.topics  # a connection known before the kill survives
    assert info.topics[N.PATH].latched
    # The rebuilt bag is complete: a second recover leaves it alone.
    assert not recover_bag(crashed).rebuilt


def test_recover_truncated_anywhere(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, n=200, chunk_size=16 * 1024)
    raw = mcap_path(bag).read_bytes()
    expected = [(m.topic, m.timestamp, m.data) for m in read_messages(bag)]
    previous = -1
    for k, cut in enumerate(range(100, len(raw), len(raw) // 7)):
        damaged = tmp_path / f'cut{k}'
        damaged.mkdir()
        (damaged / f'cut{k}.mcap').write_bytes(raw[:cut])
        out = tmp_path / f'out{k}'
        if previous <= 0 and cut < 16 * 1024:  # before the first complete chunk
            with pytest.raises(BagError, match='nothing to recover'):
                recover_bag(damaged, output=out)
            assert not out.exists()
            previous = 0
            continue
        result = recover_bag(damaged, output=out)
        assert result.truncated and result.path == out
        got = [(m.topic, m.timestamp, m.data) for m in read_messages(out)]
        assert got == expected[: len(got)]  # a prefix, in order, byte-identical
        assert len(got) >= previous
        previous = len(got)
        assert (damaged / f'cut{k}.mcap').stat().st_size == cut  # input untouched
    assert previous > len(expected) // 2


def test_recover_rejects_non_mcap(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP'):
        recover_bag(bag)
    assert not (tmp_path / '.bag.recover').exists()


# --- compression and splitting -----------------------------------------------------------------

@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_compressed_chunks_read_by_rosbags_and_mcap(tmp_path: Path, compression: str) -> None:
    plain = tmp_path / 'plain'
    write_bag(plain, n=400, chunk_size=8192)
    bag = tmp_path / compression
    written = write_bag(bag, n=400, chunk_size=8192, compression=compression)
    assert _read_with_rosbags(bag)[1] == written
    assert [(m.topic, m.timestamp, m.data) for m in read_messages(bag)] == written
    with mcap_path(bag).open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()], validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {compression}
        decoded = list(reader.iter_decoded_messages(topics=[N.ODOM]))
    assert [d.pose.pose.position.x for _, _, _, d in decoded] == [float(i) for i in range(400)]
    assert mcap_path(bag).stat().st_size < 0.7 * mcap_path(plain).stat().st_size


def test_bad_compression_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='compression'):
        BagRecorder(tmp_path / 'bag', compression='gzip')


@pytest.mark.parametrize('limit', [{'max_bag_size': 20_000}, {'max_bag_duration': 0.5}])
def test_split_bag_lists_every_file_in_one_metadata(tmp_path: Path, limit: dict) -> None:
    import yaml

    bag = tmp_path / 'bag'
    written = write_bag(bag, n=300, chunk_size=4096, **limit)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    names = meta['relative_file_paths']
    assert len(names) > 2
    assert names == [f'bag_{i}.mcap' for i in range(len(names))]
    assert sorted(p.name for p in bag.glob('*.mcap')) == sorted(names)
    assert sum(f['message_count'] for f in meta['files']) == len(written) == meta['message_count']
    assert _read_with_rosbags(bag)[1] == written
    assert [(m.topic, m.timestamp, m.data) for m in read_messages(bag)] == written
    for name, entry in zip(names, meta['files'], strict=True):
        file = bag / name
        with file.open('rb') as stream:  # each file complete, every topic in it
            summary = make_reader(stream, validate_crcs=True).get_summary()
        assert summary is not None
        assert {c.topic for c in summary.channels.values()} == {
            N.ODOM, N.DESIRED_SPEED, N.PATH}
        assert summary.statistics.message_count == entry['message_count']
        if 'max_bag_size' in limit:
            assert file.stat().st_size <= 1.3 * limit['max_bag_size']  # + index, summary
        else:
            assert entry['duration']['nanoseconds'] < 0.5e9


def test_recover_split_bag_after_kill(tmp_path: Path) -> None:
    rec = BagRecorder(tmp_path / 'live', chunk_size=2048, flush_interval=0.0,
                      max_bag_size=10_000)
    rec.open()
    rec.add_topic(N.ODOM, tp.ODOM.msgtype, qos=[make_qos()])
    for i in range(150):
        rec.write(N.ODOM, i, odom_bytes(i))
    rec.flush()
    crashed = tmp_path / 'crashed'
    crashed.mkdir()
    files = rec.files
    assert len(files) > 2
    for file in files:
        shutil.copyfile(file, crashed / file.name)
    rec.close()
    result = recover_bag(crashed)
    assert result.rebuilt and result.message_counts[N.ODOM] == 150
    assert [m.data for m in read_messages(crashed)] == [odom_bytes(i) for i in range(150)]


# --- damaged bags ------------------------------------------------------------------------------

def _damage(bag: Path, tmp_path: Path, name: str, edit: Callable[[bytes], bytes]) -> Path:
    out = tmp_path / name
    shutil.copytree(bag, out)
    file = out / 'bag.mcap'
    file.rename(out / f'{name}.mcap')
    raw = (out / f'{name}.mcap').read_bytes()
    (out / f'{name}.mcap').write_bytes(edit(raw))
    text = (out / 'metadata.yaml').read_text().replace('bag.mcap', f'{name}.mcap')
    (out / 'metadata.yaml').write_text(text)
    return out


def test_damaged_bags_give_a_bag_error_never_a_wrong_read(tmp_path: Path) -> None:
    """Truncation, byte flips, junk inserted or written over: every read either raises
    BagError or returns exactly what was written (nothing dropped silently)."""
    import random

    bag = tmp_path / 'bag'
    written = write_bag(bag, n=300, chunk_size=4096)
    size = mcap_path(bag).stat().st_size
    rng = random.Random(1)
    junk = bytes(rng.randrange(256) for _ in range(4096))
    edits = {'cut8': lambda raw: raw[:8], 'cut_half': lambda raw: raw[: size // 2],
             'insert_junk': lambda raw: raw[: size // 2] + junk + raw[size // 2:],
             'overwrite_junk': lambda raw: raw[: size // 3] + junk + raw[size // 3 + 4096:]}
    for k in range(40):
        pos = rng.randrange(size)
        edits[f'flip{k}'] = lambda raw, pos=pos: (raw[:pos] + bytes([raw[pos] ^ 0xA5])
                                                  + raw[pos + 1:])
    errors = 0
    for name, edit in edits.items():
        damaged = _damage(bag, tmp_path, name, edit)
        try:
            got = [(m.topic, m.timestamp, m.data) for m in read_messages(damaged)]
            info = bag_info(damaged)
        except BagError as err:
            errors += 1
            assert str(damaged) in str(err), name
            continue
        assert got == written, name
        assert info.message_count == len(written), name
    assert errors >= len(edits) // 2


def test_recover_skips_a_damaged_chunk_and_keeps_the_rest(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    written = write_bag(bag, n=300, chunk_size=4096)
    with mcap_path(bag).open('rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    victim = chunks[len(chunks) // 2]
    raw = bytearray(mcap_path(bag).read_bytes())
    raw[victim.chunk_start_offset + victim.chunk_length - 10] ^= 0xFF  # inside its records
    mcap_path(bag).write_bytes(bytes(raw))
    with pytest.raises(BagError, match='damaged'):
        list(read_messages(bag))
    result = recover_bag(bag, output=tmp_path / 'out')
    assert result.skipped_chunks == 1 and not result.truncated
    got = [(m.topic, m.timestamp, m.data) for m in read_messages(tmp_path / 'out')]
    lost = len(written) - len(got)  # one contiguous run: the damaged chunk's messages
    assert 0 < lost < len(written) // 4
    gap = next(i for i, (a, b) in enumerate(zip(got, written, strict=False)) if a != b)
    assert got == written[:gap] + written[gap + lost:]
    assert victim.message_start_time <= written[gap][1] <= victim.message_end_time
    in_place = recover_bag(bag)  # a CRC mismatch is not intact: rebuilt in place
    assert in_place.rebuilt and in_place.message_count == len(got)


def test_a_read_shorter_than_the_metadata_counts_is_an_error(tmp_path: Path) -> None:
    """The safety net under every reader: messages the metadata counts but the storage does
    not deliver are never dropped silently (also for a time window over the whole bag)."""
    import yaml

    bag = tmp_path / 'bag'
    write_bag(bag, n=50)
    meta_file = bag / 'metadata.yaml'
    meta = yaml.safe_load(meta_file.read_text())
    for topic in meta['rosbag2_bagfile_information']['topics_with_message_count']:
        if topic['topic_metadata']['name'] == N.ODOM:
            topic['message_count'] += 3
    meta_file.write_text(yaml.safe_dump(meta))
    info = bag_info(bag)
    with pytest.raises(BagError, match=r'/odom: 50 of 53'):
        list(read_messages(bag))
    with pytest.raises(BagError, match='damaged'):
        list(read_messages(bag, start=info.start_ns))
    window = list(read_messages(bag, start=info.start_ns + 1))  # a part: not checked
    assert len(window) == 50 + 5 - 2  # the first /odom and /desired_speed left out


# --- a split, compressed recording killed (issue: the last file left at 0 bytes) --------------

def _killed_split_bag(tmp_path: Path, compression: str = 'zstd') -> tuple[Path, int, int]:
    """What a SIGKILL leaves of a split, compressed recording: the files as they are on disk
    while the recorder writes (the last one just started). Returns (bag, messages written,
    messages flushed before the kill)."""
    rec = BagRecorder(tmp_path / 'live', chunk_size=8192, flush_interval=0.0,
                      max_bag_size=30_000, compression=compression)
    rec.open()
    rec.add_topic(N.ODOM, tp.ODOM.msgtype, qos=[make_qos()])
    rec.add_topic(N.PATH, tp.PATH.msgtype, qos=[make_qos(transient_local=True, depth=1)])
    n = 0
    while len(rec.files) < 4:  # up to the first message of a new file (in its open chunk)
        rec.write(N.ODOM, n, odom_bytes(n))
        n += 1
    crashed = tmp_path / 'crashed'
    crashed.mkdir()
    for file in rec.files:
        shutil.copyfile(file, crashed / file.name)
    rec.close()
    return crashed, n, n - 1


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_recover_a_killed_split_compressed_bag_keeps_split_and_compression(
        tmp_path: Path, compression: str) -> None:
    crashed, _, flushed = _killed_split_bag(tmp_path, compression)
    before = sorted(p.name for p in crashed.glob('*.mcap'))
    assert before[-1] == 'live_3.mcap' and len(before) == 4
    intact = {name: (crashed / name).read_bytes() for name in before[:-1]}
    result = recover_bag(crashed)
    assert result.rebuilt and result.message_counts[N.ODOM] == flushed
    assert [m.data for m in read_messages(crashed)] == [odom_bytes(i) for i in range(flushed)]
    # the complete files are kept as they were; only the unfinished one is set aside
    for name, raw in intact.items():
        assert (crashed / name).read_bytes() == raw
    assert sorted(p.name for p in crashed.glob('*.damaged')) == [
        p.name + '.damaged' for p in [crashed / before[-1]] if result.backups]
    listed = yaml_listed(crashed)
    assert listed == [n for n in before if (crashed / n).is_file()] and len(listed) >= 3
    for name in listed:
        with (crashed / name).open('rb') as stream:
            summary = make_reader(stream, validate_crcs=True).get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} <= {compression}
    assert not recover_bag(crashed).rebuilt  # now intact


def test_recover_a_split_bag_whose_last_file_is_torn_keeps_every_readable_file(
        tmp_path: Path) -> None:
    rec = BagRecorder(tmp_path / 'live', chunk_size=2048, flush_interval=0.0,
                      max_bag_size=12_000, compression='zstd')
    rec.open()
    rec.add_topic(N.ODOM, tp.ODOM.msgtype, qos=[make_qos()])
    for i in range(120):
        rec.write(N.ODOM, i, odom_bytes(i))
    rec.flush()
    for i in range(120, 123):  # the open chunk: what a kill loses
        rec.write(N.ODOM, i, odom_bytes(i))
    files = rec.files
    crashed = tmp_path / 'crashed'
    crashed.mkdir()
    for file in files:
        shutil.copyfile(file, crashed / file.name)
    rec.close()
    last = crashed / files[-1].name
    last.write_bytes(last.read_bytes()[:-5])  # torn inside its last chunk
    result = recover_bag(crashed, output=tmp_path / 'out')
    got = [m.data for m in read_messages(tmp_path / 'out')]
    assert got == [odom_bytes(i) for i in range(len(got))]
    assert 120 - len(got) <= 2048 // 100  # at most the torn chunk's messages (~100 B each)
    assert result.truncated
    assert len(yaml_listed(tmp_path / 'out')) == len(files)
    assert last.stat().st_size > 0 and not list(crashed.glob('*.damaged'))  # input untouched


def test_a_new_split_file_is_on_disk_at_once(tmp_path: Path) -> None:
    """The header of a new file reaches the disk when the file starts, so a kill right after a
    split leaves an MCAP file, not an empty one."""
    crashed, _, _ = _killed_split_bag(tmp_path)
    last = sorted(crashed.glob('*.mcap'))[-1]
    assert last.read_bytes()[:8] == b'\x89MCAP0\r\n'


def yaml_listed(bag: Path) -> list[str]:
    import yaml

    return yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['relative_file_paths']

"""recorder / player / bag storage: bytes in the bag are the bytes on the wire, and back.

The bag is always read back with independent readers (the ``mcap`` library, rosbags' Reader).
Fast DDS may pad a small serialized payload to a multiple of 4 bytes, so a message can arrive
(and be recorded) with up to 3 zero bytes appended; :func:`same_payload` allows exactly that.
"""

import os
import shutil
import signal
import struct
import subprocess
import time
from collections import defaultdict

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from conftest import BIN, FIXTURES, REPO, wait_for
from fixtures.bag_publisher import read_log
from particle_sim.bag.mcap import BagWriter
from particle_sim.bag.queue import QueuedWriter
from particle_sim.bag.recover import BagError, check_bag, recover, scan_mcap

HELPER = os.path.join(FIXTURES, 'bag_publisher.py')
PYTHON = os.path.join(BIN, 'python')
TYPES = get_typestore(Stores.ROS2_JAZZY)
FLOAT64 = 'std_msgs/msg/Float64'
MARKERS = 'visualization_msgs/msg/MarkerArray'
CLOUD = 'sensor_msgs/msg/PointCloud2'


def same_payload(received, sent):
    """True when ``received`` is ``sent``, or ``sent`` plus DDS's zero padding to 4 bytes."""
    received, sent = bytes(received), bytes(sent)
    pad = len(received) - len(sent)
    return received[:len(sent)] == sent and 0 <= pad < 4 and received[len(sent):] == bytes(pad)


def same_payloads(received, sent):
    return len(received) == len(sent) and all(map(same_payload, received, sent))


def mcap_messages(bag):
    """[(topic, log_time, bytes)] in log-time order, read with the ``mcap`` library (CRCs
    checked) from the file metadata.yaml names (or the one .mcap file)."""
    meta = os.path.join(bag, 'metadata.yaml')
    if os.path.exists(meta):
        (name,) = yaml.safe_load(open(meta))['rosbag2_bagfile_information'][
            'relative_file_paths']
        path = os.path.join(bag, name)
    else:
        (path,) = [os.path.join(bag, f) for f in os.listdir(bag) if f.endswith('.mcap')]
    with open(path, 'rb') as f:
        return [(c.topic, m.log_time, bytes(m.data))
                for _s, c, m in make_reader(f, validate_crcs=True).iter_messages(
                    log_time_order=True)]


def by_topic(items):
    out = defaultdict(list)
    for item in items:
        out[item[0]].append(item[-1])
    return out


def synthetic(n=60, big=40_000):
    """[(topic, t ns, bytes)]: small and big messages interleaved, times increasing."""
    out = []
    for i in range(n):
        out.append(('/small', 1_000_000 + i * 10_000, struct.pack('<4xd', i) + bytes(i % 7)))
        if i % 3 == 0:
            out.append(('/big', 1_000_000 + i * 10_000 + 5, os.urandom(big + i)))
    return out


def playable(n=60, big=40_000):
    """Like :func:`synthetic`, but every small message is a valid Float64 (12 bytes of CDR): a
    player cannot publish more than a fixed-size type's maximum."""
    return [(t, s, b'\x00\x01\x00\x00' + struct.pack('<d', i) if t == '/small' else d)
            for i, (t, s, d) in enumerate(synthetic(n, big))]


def write_bag(path, msgs, flush_every=None, close=True, **kw):
    w = BagWriter(path, **kw)
    w.open()
    conns = {'/small': w.add_connection('/small', FLOAT64, typestore=TYPES),
             '/big': w.add_connection('/big', MARKERS, typestore=TYPES)}
    for i, (topic, t, data) in enumerate(msgs):
        w.write(conns[topic], t, data)
        if flush_every and i % flush_every == flush_every - 1:
            w.flush()
    if close:
        w.close()
    else:
        w.storage.file.flush()
    return w


# -- storage, no DDS ---------------------------------------------------------------------------
@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_fast_writer_bytes_match_for_independent_readers(tmp_path, compression):
    pytest.importorskip('zstandard') if compression == 'zstd' else None
    msgs = synthetic()
    bag = str(tmp_path / 'bag')
    write_bag(bag, msgs, flush_every=17, compression=compression, chunk_size=4096,
              compress_large=compression == 'zstd')
    assert mcap_messages(bag) == msgs
    with Reader(bag) as r:
        assert [(c.topic, t, d) for c, t, d in r.messages()] == msgs
        assert {c.topic: c.msgcount for c in r.connections} == {'/small': 60, '/big': 20}
        assert {c.topic: c.digest for c in r.connections}['/small'] == \
            TYPES.hash_rihs01(FLOAT64)
    meta = yaml.safe_load(open(os.path.join(bag, 'metadata.yaml')))['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == 80
    assert meta['starting_time']['nanoseconds_since_epoch'] == 1_000_000


def test_big_messages_are_single_chunks_and_small_ones_batched(tmp_path):
    bag = str(tmp_path / 'bag')
    write_bag(bag, synthetic(), chunk_size=4096)
    s = scan_mcap(os.path.join(bag, 'bag.mcap'))
    assert s.intact and not s.unchecked  # closed properly, every chunk carries a CRC
    singles = [c for c in s.chunks if list(c.index) == [2]]
    assert len(singles) == 20 and all(len(c.index[2]) == 1 for c in singles)
    assert all(c.uncompressed_size >= 40_000 for c in singles)
    small = [c for c in s.chunks if 1 in c.index]
    assert sum(len(c.index[1]) for c in small) == 60


def test_sqlite3_written_from_writer_thread_and_recoverable(tmp_path):
    bag = str(tmp_path / 'bag')

    def make():
        w = BagWriter(bag, storage='sqlite3')
        w.open()
        return w

    q = QueuedWriter(make, flush_period=0.05)
    q.start()
    q.add_topic('/small', FLOAT64, '', TYPES.hash_rihs01(FLOAT64))
    msgs = [m for m in synthetic() if m[0] == '/small']
    for topic, t, data in msgs:
        q.put(topic, t, t, data)
    wait_for(lambda: q.written_msgs == len(msgs), 5, what='writes')
    flushes = q.flushes
    wait_for(lambda: q.flushes > flushes, 5, what='a commit after the last write')
    killed = str(tmp_path / 'killed')
    shutil.copytree(bag, killed)  # what a SIGKILL now would leave: no metadata.yaml
    assert not os.path.exists(os.path.join(killed, 'metadata.yaml'))
    assert q.close(10) and q.error is None
    with Reader(bag) as r:
        assert [d for _c, _t, d in r.messages()] == [m[2] for m in msgs]
    assert 'metadata.yaml rewritten' in recover(killed)
    assert sorted(os.listdir(killed)) == ['bag.db3', 'metadata.yaml']  # no copy needed
    with Reader(killed) as r:
        assert [d for _c, _t, d in r.messages()] == [m[2] for m in msgs]


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_recover_keeps_exactly_the_complete_chunks(tmp_path, compression):
    pytest.importorskip('zstandard') if compression == 'zstd' else None
    msgs = synthetic(n=90)
    src = str(tmp_path / 'src')
    write_bag(src, msgs, flush_every=10, close=False, compression=compression, chunk_size=8192)
    full = open(os.path.join(src, 'src.mcap'), 'rb').read()
    flushed_prefixes = []
    for cut in sorted({len(full)} | set(range(8, len(full), max(1, len(full) // 37)))):
        bag = tmp_path / f'cut{cut}'
        bag.mkdir()
        (bag / f'cut{cut}.mcap').write_bytes(full[:cut])
        report = recover(str(bag))
        got = mcap_messages(str(bag))
        assert got == msgs[:len(got)], f'cut at {cut}: not a prefix'
        with Reader(str(bag)) as r:
            assert [(c.topic, t, d) for c, t, d in r.messages()] == got
            assert r.message_count == len(got)
        assert f'{len(got)} messages' in report
        flushed_prefixes.append(len(got))
    # Without truncation nothing is lost: every flushed message and every big one is there.
    assert flushed_prefixes[-1] >= 90 + 30 - 10
    assert flushed_prefixes == sorted(flushed_prefixes)


def chunk_messages(chunk, msgs):
    """The messages of ``msgs`` (synthetic) that a scanned chunk holds, by channel and time."""
    topic = {1: '/small', 2: '/big'}
    keys = {(topic[cid], t) for cid, entries in chunk.index.items() for t, _ in entries}
    return [x for x in msgs if (x[0], x[1]) in keys]


def test_recover_skips_garbage_keeps_what_follows_and_reports_it(tmp_path):
    msgs = synthetic()
    src = str(tmp_path / 'src')
    write_bag(src, msgs, flush_every=5, close=False, chunk_size=4096)
    data = bytearray(open(os.path.join(src, 'src.mcap'), 'rb').read())
    s = scan_mcap(os.path.join(src, 'src.mcap'))
    chunk = s.chunks[len(s.chunks) // 2]
    data[chunk.offset] = 0xEE  # not an MCAP opcode
    bag = tmp_path / 'bad'
    bag.mkdir()
    (bag / 'bad.mcap').write_bytes(bytes(data))
    report = recover(str(bag))
    assert f'unknown record opcode 0xee at byte {chunk.offset}' in report
    assert 'located by resynchronising on record boundaries' in report
    lost = chunk_messages(chunk, msgs)
    assert lost and mcap_messages(str(bag)) == [x for x in msgs if x not in lost]


def test_clear_errors_for_bad_bags(tmp_path):
    with pytest.raises(BagError, match='not an MCAP file'):
        (tmp_path / 'junk').mkdir()
        (tmp_path / 'junk' / 'junk.mcap').write_bytes(b'hello, not a bag at all')
        recover(str(tmp_path / 'junk'))
    with pytest.raises(BagError, match='no .mcap or .db3'):
        (tmp_path / 'empty').mkdir()
        recover(str(tmp_path / 'empty'))
    with pytest.raises(BagError, match='does not exist'):
        check_bag(str(tmp_path / 'nope'))
    bag = str(tmp_path / 'bag')
    write_bag(bag, synthetic())
    path = os.path.join(bag, 'bag.mcap')
    with open(path, 'r+b') as f:
        f.truncate(os.path.getsize(path) // 2)
    with pytest.raises(BagError, match=r'truncated .*recorder --recover'):
        check_bag(bag)
    os.remove(os.path.join(bag, 'metadata.yaml'))
    with pytest.raises(BagError, match=r'no metadata.yaml.*recorder --recover'):
        check_bag(bag)


def test_recorder_recover_cli_exit_status(tmp_path):
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk.mcap').write_bytes(b'\0' * 100)
    bad = subprocess.run([os.path.join(BIN, 'recorder'), '--recover', str(tmp_path / 'junk')],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2
    assert 'recorder: error: cannot recover' in bad.stderr and 'not an MCAP' in bad.stderr
    src = str(tmp_path / 'ok')
    write_bag(src, synthetic(), flush_every=5, close=False, chunk_size=4096)
    good = subprocess.run([os.path.join(BIN, 'recorder'), '--recover', src],
                          capture_output=True, text=True, timeout=60)
    assert good.returncode == 0, good.stderr
    assert len(mcap_messages(src)) == 80


# -- live: recorder and player processes over DDS -------------------------------------------
def _subs_on(ros, topics):
    return all(ros.node.count_subscribers(t) >= 1 for t in topics)


LIVE_TOPICS = ['/particles/cloud', '/setpoints/emitter', '/setpoints/mass', '/scene/markers']


def test_record_live_publisher_byte_for_byte(ros, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray

    diags = []
    ros.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    bag = str(tmp_path / 'live')
    rec = ros.start('recorder', '--ros-args', '-p', f'output:={bag}')
    log = str(tmp_path / 'published.bin')
    pub = ros.start('python', HELPER, log, '2.0', '20', '20000')
    assert pub.wait(60) == 0, ros.logs()
    ros.spin_until(lambda: any(float(kv.value) > 0 for d in diags for s in d.status
                               for kv in s.values if kv.key == 'mb_written'),
                   10, 'diagnostics reporting MB written')
    assert ros.stop(rec, signal.SIGINT) == 0, ros.logs()

    published = by_topic([('/' + t, d) for t, _w, d in read_log(log)])
    recorded = by_topic(mcap_messages(bag))
    assert set(recorded) == set(LIVE_TOPICS)
    assert len(published['/particles/cloud']) >= 40
    for topic in LIVE_TOPICS:
        assert same_payloads(recorded[topic], published[topic]), topic
    assert len(recorded['/particles/cloud'][0]) > 20000 * 22

    with Reader(bag) as r:
        conns = {c.topic: c for c in r.connections}
    scene = conns['/scene/markers'].ext.offered_qos_profiles
    assert scene and all(q.durability.name == 'TRANSIENT_LOCAL' for q in scene)
    seg = conns['/particles/cloud'].ext.offered_qos_profiles
    assert seg and all(q.durability.name == 'VOLATILE' for q in seg)
    assert conns['/setpoints/mass'].digest == TYPES.hash_rihs01(FLOAT64)
    assert conns['/particles/cloud'].digest == TYPES.hash_rihs01(CLOUD)
    keys = {kv.key for d in diags for s in d.status for kv in s.values}
    assert {'messages_written', 'mb_written', 'queue_depth'} <= keys


def _play_and_receive(ros, bag, args, count, late=()):
    """Play ``bag``; receive segments (and the ``late`` topics, subscribed only after three
    segments arrived) until ``count`` segments are in. Returns {topic: [(receive ns, bytes)]}
    with the middleware's receive time (wall clock), not the time this process got around to
    the callback."""
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from visualization_msgs.msg import MarkerArray

    got = defaultdict(list)
    subs = []

    def subscribe(topic, latched):
        qos = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                         else DurabilityPolicy.VOLATILE)
        subs.append(ros.node.create_subscription(
            MarkerArray, topic,
            lambda data, info, t=topic: got[t].append((info['received_timestamp'], data)),
            qos, raw=True))

    segments = '/particles/segments'
    subscribe(segments, False)
    player = ros.start('player', bag, '--ros-args', '-p', 'wait_for_subscribers:=1', *args)
    if late:
        ros.spin_until(lambda: len(got[segments]) >= 3, 20, 'first segments')
        for topic in late:
            subscribe(topic, True)
    ros.spin_until(lambda: len(got[segments]) >= count and all(got[t] for t in late), 20,
                   'played segments')
    assert player.wait(20) == 0, ros.logs()
    for sub in subs:
        ros.node.destroy_subscription(sub)
    return got


def check_schedule(received, stamps, rate):
    """Receive times (ns) follow bag ``stamps`` (ns) played at ``rate``.

    Robust to a loaded machine (other suites run alongside): the least-delayed message anchors
    the schedule, most messages must be within 15 ms of it and the pace within 10 %.
    Publishing all at once, or at the wrong rate, fails all three.
    """
    due = [(t - stamps[0]) / rate / 1e9 for t in stamps]
    have = [(t - received[0]) / 1e9 for t in received]
    late = [h - d for h, d in zip(have, due)]
    late = sorted(x - min(late) for x in late)
    assert late[len(late) // 2] < 0.015, f'median lateness {late[len(late) // 2]:.3f} s'
    assert late[int(len(late) * 0.8)] < 0.05, f'lateness [s]: {late}'
    # The pace: a least-squares slope, so one message held up at the start does not count.
    slope = np.polyfit(due, have, 1)[0]
    assert abs(slope - 1.0) < 0.1, f'played at {slope:.3f} x the recorded pace'


def test_player_replays_bytes_on_schedule_with_recorded_qos(ros, tmp_path):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from particle_sim.bag.ros import to_bag_qos

    bag = str(tmp_path / 'play')
    latched = to_bag_qos(QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
    w = BagWriter(bag)
    w.open()
    seg = w.add_connection('/particles/segments', MARKERS, typestore=TYPES)
    scene = w.add_connection('/scene/markers', MARKERS, typestore=TYPES,
                             offered_qos_profiles=[latched])
    t0 = 1_700_000_000_000_000_000
    scene_bytes = os.urandom(1000)
    w.write(scene, t0, scene_bytes)
    stamps, sent = [], []
    for i in range(40):  # irregular gaps, so the schedule is really checked: 2 s in all
        t = t0 + int(i * 50e6 + (20e6 if i % 4 == 1 else 0))
        data = os.urandom(100_000 + i)
        w.write(seg, t, data)
        stamps.append(t)
        sent.append(data)
    w.close()

    # The scene is sent first; a transient-local subscriber joining later still gets it.
    got = _play_and_receive(ros, bag, [], 40, late=['/scene/markers'])
    assert [d for _t, d in got['/scene/markers']] == [scene_bytes]
    recv = got['/particles/segments']
    assert [d for _t, d in recv] == sent
    check_schedule([t for t, _d in recv], stamps, 1.0)

    fast = _play_and_receive(ros, bag, ['-p', 'rate:=2.0', '-p', 'start_offset:=0.3',
                                        '-p', 'topics:=[/particles/segments]'], 34)
    recv = fast['/particles/segments']
    assert [d for _t, d in recv] == sent[6:]
    check_schedule([t for t, _d in recv], stamps[6:], 2.0)


def test_sigkill_then_recover_loses_at_most_the_last_second(ros, tmp_path):
    bag = str(tmp_path / 'killed')
    rec = ros.start('recorder', '--ros-args', '-p', f'output:={bag}',
                    '-p', 'flush_period:=1.0')
    log = str(tmp_path / 'published.bin')
    ros.start('python', HELPER, log, '30.0', '20', '10000')
    mcap_path = os.path.join(bag, 'killed.mcap')
    # Kill once a few seconds of steady publishing have gone by.
    wait_for(lambda: os.path.exists(log) and sum(
        1 for t, _w, _d in read_log(log) if t == 'setpoints/mass') >= 6, 40, interval=0.2,
        what='a few seconds of publishing')
    os.killpg(rec.pid, signal.SIGKILL)
    kill_ns = time.time_ns()
    rec.wait(10)
    assert not os.path.exists(os.path.join(bag, 'metadata.yaml'))
    assert os.path.getsize(mcap_path) > 0
    killed = open(mcap_path, 'rb').read()
    independent = independent_count(mcap_path)
    done = subprocess.run([os.path.join(BIN, 'recorder'), '--recover', bag], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert open(mcap_path + '.orig', 'rb').read() == killed  # kept untouched

    recorded = by_topic(mcap_messages(bag))
    assert sum(len(v) for v in recorded.values()) >= independent > 0
    sent = defaultdict(list)
    for t, wall, data in read_log(log):
        sent['/' + t].append((wall, data))
    for topic in ('/particles/cloud', '/setpoints/emitter', '/setpoints/mass'):
        got = recorded[topic]
        assert got, topic
        # What was recorded is exactly what was sent, from some first message on (DDS
        # discovery decides which one), with nothing skipped.
        first = next(i for i, (_w, d) in enumerate(sent[topic]) if same_payload(got[0], d))
        assert same_payloads(got, [d for _w, d in sent[topic][first:first + len(got)]]), topic
        last_wall = sent[topic][first + len(got) - 1][0]
        lost = (kill_ns - last_wall) / 1e9
        # flush period 1 s; the 2 Hz topic may also have 0.5 s between its last two samples.
        slack = 0.5 if topic == '/setpoints/mass' else 0.0
        assert lost < 1.0 + 0.35 + slack, f'{topic}: the last {lost:.2f} s are missing'
    meta = yaml.safe_load(open(os.path.join(bag, 'metadata.yaml')))['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert counts['/particles/cloud'] == len(recorded['/particles/cloud'])
    with Reader(bag) as r:
        assert r.message_count == sum(len(v) for v in recorded.values())


def test_player_reports_a_truncated_bag_in_one_line(ros, tmp_path):
    bag = str(tmp_path / 'bag')
    write_bag(bag, synthetic())
    path = os.path.join(bag, 'bag.mcap')
    with open(path, 'r+b') as f:
        f.truncate(os.path.getsize(path) - 100)
    p = ros.start('player', bag)
    assert p.wait(30) == 2
    p.log.seek(0)
    out = p.log.read()
    assert 'player: error: cannot read bag' in out and 'recorder --recover' in out
    assert 'Traceback' not in out


# -- the recorder knows what it records (issue 17.1) ------------------------------------------
FOREIGN = os.path.join(FIXTURES, 'foreign_publisher.py')
TYPE_TOPICS = ['setpoints/emitter', 'setpoints/attractor', 'setpoints/mass', 'particles/segments',
               'scene/markers', 'curve/markers', 'setpoints/ejection']


def _statuses(diags, name='recorder: bag'):
    return [s for d in diags for s in d.status if s.name == name]


def test_recorder_records_only_the_expected_types(ros, tmp_path):
    """A foreign node publishes String and Float64 on the package's topics before the recorder
    starts, next to the real simulator and animator: only the real types are recorded, each
    foreign publisher is warned about once and counted, and a topic that only had foreign
    publishers makes the recording incomplete (exit status 3)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    from particle_sim.transport.dds import config_path

    diags = []
    ros.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    wrong = {'/particles/segments': 'std_msgs/msg/String', '/scene/markers': 'std_msgs/msg/String',
             '/setpoints/emitter': 'std_msgs/msg/Float64',
             '/setpoints/ejection': 'std_msgs/msg/Float64'}
    ros.start('python', FOREIGN, 'particles/segments=string', 'scene/markers=string',
              'setpoints/emitter=float64', 'setpoints/ejection=float64')
    params = config_path('params.yaml')
    ros.start('simulator', '--ros-args', '--params-file', params, '-p', 'particle_count:=500')
    ros.start('curve_animator', '--ros-args', '--params-file', params)

    def graph_has_everything():
        types = dict(ros.node.get_topic_names_and_types())
        return all(t in types.get(topic, []) for topic, t in wrong.items()) and \
            'visualization_msgs/msg/MarkerArray' in types.get('/particles/segments', [])

    ros.spin_until(graph_has_everything, 30, 'foreign and real publishers in the graph')

    def simulator_steps():  # (a fresh checkout's first simulator compiles its kernels first)
        return any(s.name.startswith('/simulator') and
                   int({kv.key: kv.value for kv in s.values}.get('steps_total', 0)) > 0
                   for d in diags for s in d.status)
    ros.spin_until(simulator_steps, 90, 'the simulator stepping')
    bag = str(tmp_path / 'typed')
    rec = ros.start('recorder', '--ros-args', '-p', f'output:={bag}',
                    '-p', f"topics:=[{','.join(TYPE_TOPICS)}]")

    def recorded_enough():
        # ~240 messages/s arrive once every publisher is matched (the simulator sends segments
        # only after it hears of the recorder); the foreign publishers are counted once their
        # node names are known (up to 2 s): wait for both rather than a fixed time
        st = _statuses(diags)
        kv = dict((kv.key, kv.value) for kv in st[-1].values) if st else {}
        return int(kv.get('messages_written', 0)) > 300 and \
            kv.get('wrong_type_publishers') == '4'
    ros.spin_until(recorded_enough, 40, 'the recorder writing real messages')
    ros.spin_for(1.5)  # one more diagnostics period
    status = _statuses(diags)[-1]
    values = {kv.key: kv.value for kv in status.values}
    assert values['wrong_type_publishers'] == '4', ros.logs()
    assert values['wrong_type /particles/segments'] == 'std_msgs/msg/String'
    assert status.level == b'\x01'  # WARN
    assert ros.stop(rec, signal.SIGINT) == 3, ros.logs()

    rec.log.seek(0)
    log = rec.log.read()
    for topic, t in wrong.items():
        lines = [x for x in log.splitlines() if f'ignoring a publisher of {t} on {topic}' in x]
        assert len(lines) == 1, (topic, log)
    assert 'this topic records visualization_msgs/msg/MarkerArray' in log
    assert ('incomplete recording: nothing recorded on /setpoints/ejection: only publishers of '
            'std_msgs/msg/Float64 were seen, none of geometry_msgs/msg/Vector3Stamped') in log
    assert log.count('incomplete recording') == 1

    with open(os.path.join(bag, 'typed.mcap'), 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        types = {c.topic: summary.schemas[c.schema_id].name
                 for c in summary.channels.values()}
        msgs = by_topic((c.topic, bytes(m.data)) for _s, c, m in reader.iter_messages())
    assert types == {'/particles/segments': 'visualization_msgs/msg/MarkerArray',
                     '/scene/markers': 'visualization_msgs/msg/MarkerArray',
                     '/curve/markers': 'visualization_msgs/msg/MarkerArray',
                     '/setpoints/emitter': 'geometry_msgs/msg/PointStamped',
                     '/setpoints/attractor': 'geometry_msgs/msg/PointStamped',
                     '/setpoints/mass': 'std_msgs/msg/Float64'}
    assert len(msgs['/particles/segments']) > 10 and msgs['/scene/markers'], (
        {t: len(m) for t, m in msgs.items()}, values, ros.logs())
    for data in msgs['/particles/segments']:  # every one a real frame, no String among them
        frame = deserialize_message(data, MarkerArray)
        assert frame.markers[0].ns == 'segments' and len(frame.markers[0].points) == 1000
    assert all(len(d) > 8 and b'foreign' not in d for d in msgs['/setpoints/emitter'])


# -- no code runs because of bag contents (issue 17.3) ------------------------------------------
def crafted_bag(path, msgtype):
    """A well-formed bag whose one topic claims ``msgtype``, with an embedded definition."""
    from particle_sim.bag.queue import NO_HASH

    w = BagWriter(path)
    w.open()
    c = w.add_connection('/crafted', msgtype, msgdef='string data', rihs01=NO_HASH)
    w.write(c, 1_000_000, b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00')
    w.close()


def test_a_crafted_bag_cannot_run_module_code(ros, tmp_path):
    marker = tmp_path / 'marker'
    site = tmp_path / 'site'
    (site / 'evilpkg' / 'msg').mkdir(parents=True)
    code = f'open({str(marker)!r}, "w").write("ran")\n'
    for rel in ('evilpkg/__init__.py', 'evilpkg/msg/__init__.py', 'evilpkg/msg/_boom.py'):
        (site / rel).write_text(code + ('class Boom:\n    pass\n' if 'boom' in rel else ''))
    (site / 'evilpkg' / 'evilpkg_s__rosidl_typesupport_c.so').write_bytes(b'')
    env = ros.env(PYTHONPATH=str(site))
    for msgtype in ('this/msg/Zen', 'evilpkg/msg/Boom', 'os/msg/System', 'x;y/msg/Z'):
        bag = str(tmp_path / msgtype.replace('/', '_').replace(';', '_'))
        crafted_bag(bag, msgtype)
        p = ros.start('player', bag, env=env)
        assert p.wait(30) == 2, ros.logs()
        p.log.seek(0)
        out = p.log.read()
        lines = [x for x in out.splitlines() if x.strip()]
        assert lines == [lines[0]] and lines[0].startswith('player: error: cannot play '
                                                           '/crafted: '), out
        assert msgtype in lines[0] or repr(msgtype) in lines[0]
        assert 'Beautiful is better than ugly' not in out and 'Traceback' not in out
    assert not marker.exists(), 'module code of a package named by a bag ran'


# -- recovery never loses a readable message (issue 17.2) ---------------------------------------
def independent_count(path):
    """The most messages any independent reader gets from the MCAP file ``path``: the ``mcap``
    library (indexed reader, and its record stream: linear, CRCs checked) and rosbags' MCAP
    storage, each counted up to where it fails."""
    from pathlib import Path

    from mcap.reader import SeekingReader
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2.storage_mcap import McapReader

    def indexed(f):
        return SeekingReader(f, validate_crcs=True).iter_messages()

    def stream(f):
        return (r for r in StreamReader(f, validate_crcs=True).records
                if isinstance(r, Message))

    def rosbags(_f):
        r = McapReader(Path(path))
        r.open()
        return r.messages(r.connections)

    counts = []
    for read in (indexed, stream, rosbags):
        n = 0
        try:
            with open(path, 'rb') as f:
                for _ in read(f):
                    n += 1
        except Exception:  # noqa: BLE001 - a damaged file: count what came before
            pass
        counts.append(n)
    return max(counts)


def recover_cli(bag):
    out = subprocess.run([os.path.join(BIN, 'recorder'), '--recover', str(bag)],
                         capture_output=True, text=True, timeout=120)
    return out.returncode, out.stdout + out.stderr


def damaged_copy(tmp_path, name, src_bag, edit):
    """A copy of ``src_bag`` (directory) named ``name`` whose MCAP bytes went through
    ``edit(bytearray)``; returns (bag dir, mcap path, the damaged bytes)."""
    bag = tmp_path / name
    shutil.copytree(src_bag, bag)
    (old,) = [p for p in bag.iterdir() if p.suffix == '.mcap']
    path = bag / f'{name}.mcap'
    data = bytearray(old.read_bytes())
    old.unlink()
    edit(data)
    path.write_bytes(bytes(data))
    meta = bag / 'metadata.yaml'
    if meta.exists():
        meta.write_text(meta.read_text().replace(old.name, path.name))
    return bag, path, bytes(data)


def check_recovery(bag, path, damaged, written, expect_at_least=None):
    """Run ``recorder --recover``; the original bytes are kept, the result is complete, holds
    at least what independent readers read from the damaged file, and every message in it is
    byte-identical to one that was written."""
    independent = independent_count(path)
    status, report = recover_cli(bag)
    assert status == 0, report
    assert (bag / (path.name + '.orig')).read_bytes() == damaged  # untouched
    got = mcap_messages(str(bag))
    with Reader(str(bag)) as r:
        assert [(c.topic, t, bytes(d)) for c, t, d in r.messages()] == got
    assert len(got) >= independent, (len(got), independent, report)
    assert len(got) >= (expect_at_least or 1)
    assert set(got) <= set(written), 'a recovered message differs from every written one'
    assert len(set(got)) == len(got)
    return got, report, independent


@pytest.fixture
def closed_bag(tmp_path):
    msgs = synthetic(n=120)
    src = tmp_path / 'written'
    write_bag(str(src), msgs, flush_every=10, chunk_size=8192)
    return src, msgs


def test_recover_a_corrupt_header_record_keeps_every_message(tmp_path, closed_bag):
    src, msgs = closed_bag

    def edit(data):
        data[8:8 + 9] = b'\xff' * 9  # the Header record's opcode and length

    bag, path, damaged = damaged_copy(tmp_path, 'header', src, edit)
    got, report, independent = check_recovery(bag, path, damaged, msgs)
    assert independent == len(msgs) and got == msgs
    assert 'skipped bytes 8..' in report and 'kept unchanged as header.mcap.orig' in report


def test_recover_40_flipped_bytes_in_the_summary(tmp_path, closed_bag):
    src, msgs = closed_bag
    size = os.path.getsize(src / 'written.mcap')
    with open(src / 'written.mcap', 'rb') as f:
        f.seek(size - 8 - 29 + 9)
        (summary_at,) = struct.unpack('<Q', f.read(8))
    rng = np.random.default_rng(40)

    def edit(data):
        for i in rng.choice(np.arange(summary_at, size - 8 - 29), 40, replace=False):
            data[i] ^= int(rng.integers(1, 256))

    bag, path, damaged = damaged_copy(tmp_path, 'summary', src, edit)
    p = subprocess.run([os.path.join(BIN, 'player'), str(bag)], capture_output=True, text=True,
                       timeout=60, env=dict(os.environ, ROS_DOMAIN_ID='0',
                                            ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))
    assert p.returncode == 2 and 'summary CRC mismatch' in p.stderr, p.stderr
    got, report, _ = check_recovery(bag, path, damaged, msgs)
    assert got == msgs and 'summary unusable: summary CRC mismatch' in report


def test_recover_a_sigkilled_recording_matches_independent_readers(tmp_path, closed_bag):
    src, msgs = closed_bag
    w_src = tmp_path / 'open'
    w = write_bag(str(w_src), msgs, flush_every=10, close=False, chunk_size=8192)
    full = open(w.storage.path, 'rb').read()

    def edit(data):
        del data[len(data) * 3 // 4:]  # the recorder died mid-write

    os.makedirs(tmp_path / 'src_killed')
    (tmp_path / 'src_killed' / 'x.mcap').write_bytes(full)
    bag, path, damaged = damaged_copy(tmp_path, 'killed', tmp_path / 'src_killed', edit)
    got, report, independent = check_recovery(bag, path, damaged, msgs)
    assert got == msgs[:len(got)] and len(got) >= independent > 0
    assert 'the file ends inside a record' in report


def test_recover_is_idempotent_and_leaves_a_complete_bag_alone(tmp_path, closed_bag):
    src, msgs = closed_bag
    bag = tmp_path / 'fine'
    shutil.copytree(src, bag)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    status, report = recover_cli(bag)
    assert status == 0 and 'complete; every chunk CRC and the summary verified' in report
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


@pytest.fixture
def small_disk(tmp_path):
    """A 6 MB tmpfs (root only), unmounted afterwards; yields (mount point, resize(MB))."""
    point = tmp_path / 'disk'
    point.mkdir()
    if os.geteuid() != 0 or subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=6m', 'tmpfs',
                                            str(point)], capture_output=True).returncode:
        pytest.skip('needs root to mount a small tmpfs (a disk that fills up)')

    def resize(mb):
        subprocess.run(['mount', '-o', f'remount,size={mb}m', str(point)], check=True)

    try:
        yield point, resize
    finally:
        subprocess.run(['umount', '-l', str(point)], capture_output=True)


def test_recover_sqlite3_after_a_full_disk_with_a_hot_journal(ros, tmp_path, small_disk):
    """The recorder dies with its disk full and a transaction open (a hot -journal). Recovery
    refuses while there is no room (changing nothing), and once there is, rolls the journal
    back on a copy: at least what independent readers get, every message as it was sent."""
    from pathlib import Path

    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    disk, resize = small_disk
    bag = disk / 'full'
    rec = ros.start('recorder', '--ros-args', '-p', f'output:={bag}', '-p', 'storage:=sqlite3',
                    '-p', 'flush_period:=2.0')
    log = str(tmp_path / 'published.bin')
    ros.start('python', HELPER, log, '30.0', '10', '5000')
    db = bag / 'full.db3'
    journal = bag / 'full.db3-journal'
    wait_for(lambda: journal.exists() and shutil.disk_usage(disk).free < 1_500_000, 40,
             interval=0.05, what='a transaction open on a nearly full disk')
    os.killpg(rec.pid, signal.SIGKILL)
    rec.wait(10)
    assert journal.exists() and journal.stat().st_size > 0
    damaged = {p.name: p.read_bytes() for p in bag.iterdir()}

    def independent():
        counts = []
        r = Sqlite3Reader(Path(db))  # opens it immutable: the journal is not looked at
        try:
            r.open()
            counts.append(sum(1 for _ in r.messages(r.connections)))
        except Exception:  # noqa: BLE001 - counts as nothing read
            counts.append(0)
        copy = tmp_path / 'plain.db3'  # the database file alone, as a naive copy sees it
        shutil.copyfile(db, copy)
        try:
            import sqlite3

            counts.append(sqlite3.connect(copy).execute(
                'SELECT COUNT(*) FROM messages').fetchone()[0])
        except Exception:  # noqa: BLE001
            counts.append(0)
        return max(counts)

    readable = independent()
    print(f'independent readers: {readable} messages')
    status, report = recover_cli(bag)
    assert status == 2 and 'not enough space' in report and 'nothing was changed' in report
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == damaged
    resize(64)  # the user frees some space
    status, report = recover_cli(bag)
    assert status == 0, report
    print(report)
    assert 'rolled back on a copy' in report
    assert (bag / 'full.db3.orig').read_bytes() == damaged['full.db3']
    assert (bag / 'full.db3.orig-journal').read_bytes() == damaged['full.db3-journal']
    with Reader(str(bag)) as r:
        got = [(c.topic, bytes(d)) for c, _t, d in r.messages()]
    assert len(got) >= readable and len(got) > 5, (len(got), readable)
    sent = by_topic([('/' + t, d) for t, _w, d in read_log(log)])
    for topic, data in got:
        assert any(same_payload(data, s) for s in sent[topic]), topic


# -- corruption is caught, not replayed (issue 15.2) ---------------------------------------------
def test_player_stops_at_a_corrupt_chunk_in_one_line_or_skips_it(ros, tmp_path):
    msgs = playable(n=60)
    src = str(tmp_path / 'src')
    write_bag(src, msgs, flush_every=10, chunk_size=8192)
    s = scan_mcap(os.path.join(src, 'src.mcap'))
    chunk = [c for c in s.chunks if c.length > 1000][len(s.chunks) // 4]
    rng = np.random.default_rng(200)

    def edit(data):
        for i in rng.choice(np.arange(chunk.offset, chunk.offset + chunk.length), 200,
                            replace=False):
            data[i] ^= int(rng.integers(1, 256))

    bag, _path, _ = damaged_copy(tmp_path, 'flipped', src, edit)
    lost = chunk_messages(chunk, msgs)
    for args, played in (([], None), (['--skip-corrupt'], len(msgs) - len(lost)),
                         (['--ros-args', '-p', 'skip_corrupt:=true'], len(msgs) - len(lost))):
        p = ros.start('player', str(bag), *args)
        assert p.wait(60) == 1, ros.logs()
        p.log.seek(0)
        out = p.log.read()
        errors = [x for x in out.splitlines() if '[ERROR]' in x]
        assert len(errors) == 1, out
        assert 'corrupt chunk (' in errors[0] and f'at byte {chunk.offset} of' in errors[0]
        assert 'Traceback' not in out
        if played is None:
            assert 'playback stopped' in errors[0]
        else:
            assert errors[0].split(': ', 1)[1].startswith('skipping corrupt chunk')
            assert f'played {played} messages, skipped 1 corrupt chunks' in out


def test_player_and_recover_bound_a_2_62_byte_record(ros, tmp_path):
    msgs = playable(n=30)
    src = str(tmp_path / 'src')
    write_bag(src, msgs, flush_every=10, chunk_size=8192)
    first = scan_mcap(os.path.join(src, 'src.mcap')).chunks[0]

    def edit(data):
        struct.pack_into('<Q', data, first.offset + 1, 2**62)

    bag, path, damaged = damaged_copy(tmp_path, 'huge', src, edit)
    p = ros.start('player', str(bag))
    assert p.wait(60) == 1, ros.logs()
    p.log.seek(0)
    out = p.log.read()
    assert 'claims 4611686018427387904 bytes' in out and f'at byte {first.offset}' in out
    assert 'MemoryError' not in out and 'Traceback' not in out
    got, report, _ = check_recovery(bag, path, damaged, msgs)
    assert got == msgs  # the chunk index gives the chunk's real length; its CRC matches

"""particles/cloud in bags: the recorder takes the cloud (not the segments) by default, the
player replays it byte for byte, and the segments are still recordable by name."""

import os
import signal

import numpy as np
from mcap.reader import make_reader
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from particle_sim.ros.recorder_params import DEFAULT_TOPICS, SPECS
from particle_sim.transport.dds import config_path
from particle_sim.transport.topics import expected_type
from particle_sim.wire.cloud import decode_cloud, field

PARAMS = config_path('params.yaml')


def test_the_default_topics_are_the_cloud_not_the_segments():
    assert 'particles/cloud' in DEFAULT_TOPICS and 'particles/segments' not in DEFAULT_TOPICS
    assert next(s for s in SPECS if s.name == 'topics').default == DEFAULT_TOPICS
    for topic in ('/particles/cloud', '/shard3/particles/cloud'):
        assert expected_type(topic) == 'sensor_msgs/msg/PointCloud2'
    assert expected_type('/particles/segments') == 'visualization_msgs/msg/MarkerArray'


def read_bag(bag):
    name = os.path.basename(bag) + '.mcap'
    with open(os.path.join(bag, name), 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        msgs = {}
        for _s, c, m in reader.iter_messages():
            msgs.setdefault(c.topic, []).append(bytes(m.data))
    return types, msgs


def record(ros, bag, *args, until=lambda msgs: True, what='messages'):
    rec = ros.start('recorder', '--ros-args', '-p', f'output:={bag}', *args)
    diags = []
    from diagnostic_msgs.msg import DiagnosticArray

    sub = ros.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)

    def written():
        for d in diags:
            for s in d.status:
                if s.name.endswith('recorder: bag'):
                    kv = {k.key: k.value for k in s.values}
                    if int(kv['messages_written']) >= 60:
                        return True
        return False

    ros.spin_until(written, 40, f'the recorder writing {what}')
    ros.spin_for(2.0)  # a couple of seconds of everything
    ros.node.destroy_subscription(sub)
    assert ros.stop(rec, signal.SIGINT) == 0, ros.logs()


def test_record_the_cloud_by_default_and_replay_it(ros, tmp_path):
    sim = ros.start('simulator', '--ros-args', '--params-file', PARAMS,
                    '-p', 'particle_count:=3000')
    anim = ros.start('curve_animator', '--ros-args', '--params-file', PARAMS)
    bag = str(tmp_path / 'cloud')
    record(ros, bag)
    for p in (sim, anim):  # the player is the only publisher now
        assert ros.stop(p) == 0, ros.logs()
    types, msgs = read_bag(bag)
    assert types['/particles/cloud'] == 'sensor_msgs/msg/PointCloud2'
    assert '/particles/segments' not in types
    clouds = msgs['/particles/cloud']
    assert len(clouds) > 20
    for data in clouds[:5]:
        c = decode_cloud(data)
        assert c.width == 3000 and c.frame_id == 'map' and len(data) < 3000 * 22 + 400
        assert np.isfinite(field(c, 'x')).all()

    # The player replays it: a subscriber gets the recorded bytes, in order.
    got = []
    ros.node.create_subscription(PointCloud2, '/particles/cloud', got.append,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
                                 raw=True)
    player = ros.start('player', bag, '--ros-args', '-p', 'wait_for_subscribers:=1',
                       '-p', 'topics:=[/particles/cloud]', '-r', '__node:=cloud_player')
    ros.spin_until(lambda: player.poll() is not None and len(got) >= len(clouds) or
                   player.poll() not in (None, 0), 60, 'the played cloud')
    assert player.wait(10) == 0, ros.logs()
    assert [bytes(g) for g in got] == clouds


def test_segments_stay_recordable_by_name(ros, tmp_path):
    ros.start('simulator', '--ros-args', '--params-file', PARAMS, '-p', 'particle_count:=1000')
    bag = str(tmp_path / 'both')
    record(ros, bag, '-p', 'topics:=[particles/segments, particles/cloud]',
           what='segments and cloud')
    types, msgs = read_bag(bag)
    assert types == {'/particles/segments': 'visualization_msgs/msg/MarkerArray',
                     '/particles/cloud': 'sensor_msgs/msg/PointCloud2'}
    seg, pc = msgs['/particles/segments'], msgs['/particles/cloud']
    assert seg and pc
    # Per message, the cloud costs under 30 % of the segments (22 against 80 bytes a particle).
    ratio = np.mean([len(m) for m in pc]) / np.mean([len(m) for m in seg])
    assert ratio < 0.3, ratio

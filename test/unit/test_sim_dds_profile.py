"""The shipped Fast DDS profiles: big SHM segments plus UDPv4, builtin transports off (static)."""

import glob
import os
import sys
import xml.etree.ElementTree as ET

import pytest

from particle_sim.transport import distro
from particle_sim.transport.dds import PROFILES, apply_fastdds_profile, profile_path

# Fast DDS 3's schema namespace (fastdds_profiles.xsd). Fast DDS 2.14's parser ignores the
# namespace, so Jazzy applies the same files (test/integration/test_dds_roles.py maps them).
FASTDDS3_NS = 'http://www.eprosima.com'
NS = {'f': FASTDDS3_NS}


def test_profile_lists_shm_64mb_and_udpv4_and_disables_builtins():
    root = ET.parse(profile_path()).getroot()
    kinds = {d.findtext('f:transport_id', namespaces=NS): d
             for d in root.findall('f:transport_descriptors/f:transport_descriptor', NS)}
    types = {k: d.findtext('f:type', namespaces=NS) for k, d in kinds.items()}
    assert sorted(types.values()) == ['SHM', 'UDPv4']
    shm = next(d for d in kinds.values() if d.findtext('f:type', namespaces=NS) == 'SHM')
    assert int(shm.findtext('f:segment_size', namespaces=NS)) == 64 * 1024 * 1024
    (part,) = root.findall('f:participant', NS)
    assert part.get('is_default_profile') == 'true'
    assert part.findtext('f:rtps/f:useBuiltinTransports', namespaces=NS) == 'false'
    used = [t.text for t in part.findall('f:rtps/f:userTransports/f:transport_id', NS)]
    assert sorted(used) == sorted(kinds)
    for kind in ('data_writer', 'data_reader'):
        (e,) = [e for e in root.findall(f'f:{kind}', NS) if e.get('is_default_profile')]
        assert e.findtext('f:historyMemoryPolicy', namespaces=NS) == 'PREALLOCATED_WITH_REALLOC'


@pytest.mark.parametrize('role', sorted(PROFILES))
def test_remote_readers_get_a_receive_buffer_that_holds_a_burst_of_fragments(role):
    root = ET.parse(profile_path(role)).getroot()
    (udp,) = [d for d in root.findall('f:transport_descriptors/f:transport_descriptor', NS)
              if d.findtext('f:type', namespaces=NS) == 'UDPv4']
    # where big frames are received (the viewer, the recorder; the simulator for symmetry)
    want = None if role == 'udp' else '4194304'
    assert udp.findtext('f:receiveBufferSize', namespaces=NS) == want
    # Fast DDS's own writer behaviour: heartbeats piggybacked (quick repair, quick acks)
    assert not [e for e in root.iter() if e.tag.endswith('disable_heartbeat_piggyback')]


@pytest.mark.parametrize('role', sorted(PROFILES))
def test_services_wait_seconds_not_100_ms_for_a_clients_reply_reader(role):
    # rmw_fastrtps reads the data_writer profile "service" for every reply writer and waits
    # up to its max_blocking_time for the client's reader (test_multihost.py proves it).
    root = ET.parse(profile_path(role)).getroot()
    (svc,) = [e for e in root.findall('f:data_writer', NS) if e.get('profile_name') == 'service']
    assert svc.get('is_default_profile') is None  # the topics' writers keep their own profile
    wait = svc.find('f:qos/f:reliability/f:max_blocking_time', NS)
    seconds = int(wait.findtext('f:sec', namespaces=NS)) + \
        1e-9 * int(wait.findtext('f:nanosec', namespaces=NS))
    assert seconds == 3.0
    assert svc.findtext('f:historyMemoryPolicy', namespaces=NS) == 'PREALLOCATED_WITH_REALLOC'


@pytest.mark.parametrize('role', sorted(PROFILES))
def test_every_profile_is_in_the_fast_dds_3_namespace(role):
    root = ET.parse(profile_path(role)).getroot()
    assert root.tag == f'{{{FASTDDS3_NS}}}profiles'
    # the schema shipped with Fast DDS 3 (the Kilted wheels) says the same
    for xsd in glob.glob(os.path.join(sys.prefix, 'share', 'fastdds', 'fastdds_profiles.xsd')):
        assert ET.parse(xsd).getroot().get('targetNamespace') == FASTDDS3_NS


@pytest.mark.parametrize('name, variable', [('jazzy', 'FASTRTPS_DEFAULT_PROFILES_FILE'),
                                            ('kilted', 'FASTDDS_DEFAULT_PROFILES_FILE')])
def test_the_profile_goes_in_the_one_variable_this_distros_fast_dds_reads(name, variable):
    env = {'ROS_DISTRO': name}
    assert apply_fastdds_profile(env) == profile_path()
    assert env == {'ROS_DISTRO': name, variable: profile_path()}
    mine = {'ROS_DISTRO': name, 'FASTDDS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}
    assert apply_fastdds_profile(mine) is None and mine == {
        'ROS_DISTRO': name, 'FASTDDS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}


def test_the_distro_comes_from_ros_distro_or_else_the_installed_rclpy():
    assert distro.ros_distro({'ROS_DISTRO': 'Kilted'}) == 'kilted'
    major = int(distro.rclpy_version().split('.')[0])
    assert distro.ros_distro({}) == distro.RCLPY_MAJOR[major]  # this venv's wheels
    # an unknown distro: the library decides, and failing that both variables are set
    env = {'ROS_DISTRO': 'rolling', 'LD_LIBRARY_PATH': ''}
    assert distro.profile_variables(env) in (('FASTRTPS_DEFAULT_PROFILES_FILE',),
                                             ('FASTDDS_DEFAULT_PROFILES_FILE',))
    assert distro.fastdds_major(env) == distro.FASTDDS_MAJOR[distro.ros_distro({})]


def test_small_profile_is_udp_only_with_the_same_qos():
    def parts(path):
        root = ET.parse(path).getroot()
        kinds = [e.text for e in root.iter() if e.tag.endswith('}type')]
        qos = [ET.tostring(e) for e in root if e.tag.endswith(('data_writer', 'data_reader'))]
        return kinds, qos

    (big, big_qos), (small, small_qos) = parts(profile_path()), parts(profile_path('udp'))
    assert big == ['SHM', 'UDPv4'] and small == ['UDPv4']
    assert big_qos == small_qos
    env = {}
    assert apply_fastdds_profile(env, role='udp') == profile_path('udp')
    assert set(env.values()) == {profile_path('udp')}


def test_reader_profile_is_the_large_one_with_a_4_mb_segment():
    def body(path):
        root = ET.parse(path).getroot()
        size = next(e for e in root.iter() if e.tag.endswith('segment_size'))
        value, size.text = int(size.text), ''
        for c in list(root.iter()):
            c.tail = None
        return value, ET.tostring(root)

    (big, rest), (small, rest_reader) = body(profile_path()), body(profile_path('reader'))
    assert (big, small) == (64 * 2**20, 4 * 2**20)
    assert rest == rest_reader  # same transports and QoS

"""The recorder against values that cannot work and hostile peers (issue 14), as a process:

- ``max_queue_mb`` is judged against the memory the process may still take, at start-up (one
  line, status 2) and on set, with the bytes: a queue the machine cannot hold would end in the
  OOM killer instead of counted drops;
- a foreign publisher's node name, as discovery announces it, is logged cut short.
"""

import os
import resource
import subprocess

from conftest import BIN, FIXTURES
from fixtures.node_client import NodeClient
from particle_sim.simulation import memory

FOREIGN = os.path.join(FIXTURES, 'foreign_publisher.py')


def test_a_write_queue_that_cannot_fit_is_refused_with_the_bytes(ros, tmp_path):
    free, _ = memory.headroom()
    too_big = (free + 2e9) / 1e6  # [MB] 2 GB more than this process may take
    res = subprocess.run([f'{BIN}/recorder', '--ros-args', '-p', f'output:={tmp_path}/a',
                          '-p', f'max_queue_mb:={too_big:.1f}'], env=ros.env(),
                         capture_output=True, text=True, timeout=60)
    err = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(err) == 1, res.stdout + res.stderr
    assert f'max_queue_mb {float(f"{too_big:.1f}"):g} would let the write queue hold' in err[0]
    assert 'bytes MemAvailable leaves' in err[0] or 'limit' in err[0], err[0]
    assert not os.path.exists(tmp_path / 'a')

    proc = ros.start('recorder', '--ros-args', '-p', f'output:={tmp_path}/b')
    client = NodeClient(ros, 'recorder', proc)
    res = client.set('max_queue_mb', float(f'{too_big:.1f}'))
    assert not res.successful and 'run out of memory before it drops' in res.reason, res.reason
    assert client.get('max_queue_mb') == 2048.0
    client.set_ok('max_queue_mb', 64.0)
    assert client.get('max_queue_mb') == 64.0


def test_a_foreign_node_name_is_logged_cut_short(ros, tmp_path):
    name = 'n' * 200  # near the longest rclpy takes (its service names stay under 247)
    ros.start('python', FOREIGN, 'setpoints/emitter=string', '--ros-args', '-r',
              f'__node:={name}')
    proc = ros.start('recorder', '--ros-args', '-p', f'output:={tmp_path}/c')
    client = NodeClient(ros, 'recorder', proc)
    ros.spin_until(lambda: 'ignoring a publisher of std_msgs/msg/String' in client.log(), 30,
                   'the warning about the foreign publisher')
    (line,) = [ln for ln in client.log().splitlines() if 'ignoring a publisher' in ln]
    assert '(201 characters)' in line and name not in line and len(line) < 400, line


def test_the_default_queue_shrinks_to_fit_a_small_machine(ros, tmp_path):
    """Under an address-space limit that leaves less than the default 2048 MB, the recorder
    starts anyway, with half the room as its bound, and says so."""
    limit = 1_900_000_000  # [bytes] the recorder maps about 0.8 GB itself

    def small():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    proc = ros.start('recorder', '--ros-args', '-p', f'output:={tmp_path}/d', preexec_fn=small)
    client = NodeClient(ros, 'recorder', proc)
    mb = client.get('max_queue_mb')
    assert 1.0 <= mb < 0.5 * (limit / 1e6), mb
    proc.log.seek(0)
    text = proc.log.read()
    assert 'the default 2048 MB does not fit' in text and f'using {mb:g} MB' in text, text
    assert proc.poll() is None

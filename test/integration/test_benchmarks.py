"""Every benchmark runs at its ``--smoke`` size (seconds each), so none of them can rot.

The figures are not judged here (docs/PERFORMANCE.md records full runs on a quiet machine):
each run must end with status 0 and print the line its figures end with.
"""

import json
import os
import re
import subprocess
import sys

import pytest

from conftest import REPO

# (benchmark and its arguments, whether it talks DDS, text its last figures contain)
CASES = [
    (['physics'], False, 'continuous'),
    (['codec'], False, 'segments'),
    (['rate', 'transport'], True, 'received'),
    (['rate', 'e2e'], True, 'reader depth 1: received'),
    (['rate', 'storm'], True, 'stepped'),
    (['render'], False, 'worst viewer/bare ratio'),
    (['bag', '--e2e'], True, 'frames recorded'),
    (['bag_integrity'], False, 'by recover 10/10 (100 %)'),
    (['shards'], True, 'ms per step'),
    (['params'], True, 'storm/quiet'),
    (['cloud', 'local'], True, 'particles cloud/segments'),
    (['cloud', 'deserialize'], False, 'deserialize cloud/segments'),
    (['cloud', 'bag'], True, 'bag bytes per particle-second cloud/segments'),
    (['stall', '--player'], True, 'player, probe b stopped'),
]


def run(args, timeout=240):
    return subprocess.run([sys.executable, '-m', 'benchmarks.' + args[0], *args[1:], '--smoke'],
                          cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, PYTHONUNBUFFERED='1'))


@pytest.mark.parametrize('args, dds, tail', CASES, ids=[' '.join(c[0]) for c in CASES])
def test_benchmark_runs_at_smoke_size(args, dds, tail, ros_domain):
    out = run(args + (['--domain', str(ros_domain)] if dds else []))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert tail in out.stdout, out.stdout[-3000:]


def test_soak_runs_at_smoke_size(ros_domain, tmp_path):
    # A few seconds are mostly start-up, so the verdict may well be FAIL: only check it ran.
    out = run(['soak', '--domain', str(ros_domain), '--out', str(tmp_path)])
    assert out.returncode in (0, 1), out.stdout[-3000:] + out.stderr[-3000:]
    assert 'soak: PASS' in out.stdout or 'soak: FAIL' in out.stdout, out.stdout[-3000:]
    result = json.loads((tmp_path / 'soak.json').read_text())
    assert result['samples'] and 'Traceback' not in out.stderr


def test_the_two_host_benchmark_runs_at_smoke_size(ros_domain):
    if os.geteuid() != 0:
        pytest.skip('the two-host benchmark needs root (network namespaces)')
    out = run(['cloud', 'hosts', '--domain', str(ros_domain)])
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert '1gbit    2000 particles cloud/segments' in out.stdout, out.stdout[-3000:]
    assert 'particles at 30 Hz, cloud/segments' in out.stdout, out.stdout[-3000:]
    used = re.findall(r'hosts (\S+) and (\S+)', out.stdout)
    left = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert used and not {n for pair in used for n in pair} & {ln.split()[0] for ln in
                                                               left.splitlines() if ln}

"""Process-wide tuning: one call makes every setting and says, in one line, what it did."""

import json
import os
import subprocess
import sys

from particle_sim.transport.dds import profile_path

TUNE = '''
import json, os, sys
from particle_sim.transport.tuning import tune_process
t = tune_process(role=sys.argv[1], switch_interval=float(sys.argv[2]) or None)
print(json.dumps([t.describe(), sys.getswitchinterval(), os.environ.get('OMP_WAIT_POLICY')]))
'''


def tune(role, switch_interval=0.0, **env):
    """Run tune_process in a fresh interpreter (it changes the whole process)."""
    base = {k: v for k, v in os.environ.items()
            if k not in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                         'PARTICLE_SIM_MALLOC_TUNING', 'OMP_WAIT_POLICY')}
    out = subprocess.run([sys.executable, '-c', TUNE, role, str(switch_interval)],
                         env=dict(base, **env), capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_the_line_names_the_role_profile_the_thresholds_and_the_switch_interval():
    line, interval, omp = tune('reader', 0.0005)
    assert f'Fast DDS profile {profile_path("reader")} (role reader)' in line
    assert 'malloc thresholds mmap 32 MB, trim 256 MB' in line
    assert 'GIL switch interval 0.5 ms' in line and interval == 0.0005
    assert 'gc.freeze()' in line
    assert 'OMP_WAIT_POLICY PASSIVE' in line and omp == 'PASSIVE'  # numba's threads sleep


def test_a_users_profile_and_opt_out_are_named_and_the_default_interval_kept():
    line, interval, omp = tune('large', FASTRTPS_DEFAULT_PROFILES_FILE='/etc/mine.xml',
                               PARTICLE_SIM_MALLOC_TUNING='0', OMP_WAIT_POLICY='ACTIVE')
    assert "user's FASTRTPS_DEFAULT_PROFILES_FILE=/etc/mine.xml" in line
    assert 'malloc defaults (PARTICLE_SIM_MALLOC_TUNING=0)' in line
    assert interval == 0.005  # Python's own
    assert 'OMP_WAIT_POLICY ACTIVE' in line and omp == 'ACTIVE'  # the user's choice stays

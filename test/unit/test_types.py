"""mypy is clean on the typed API: the core, the wire codec, the simulator runtime, the curve
maths, the parameter modules and the small transport and ROS helpers (config: setup.cfg)."""

import os
import subprocess
import sys

from conftest import REPO

TYPED = [
    'particle_sim/core', 'particle_sim/wire', 'particle_sim/simulation',
    'curve_animator/bezier.py', 'curve_animator/curve_file.py', 'curve_animator/params.py',
    'particle_sim/ros/spec.py', 'particle_sim/ros/params.py',
    'particle_sim/ros/simulator_params.py', 'particle_sim/ros/viewer_params.py',
    'particle_sim/ros/recorder_params.py', 'particle_sim/ros/player_params.py',
    'particle_sim/ros/diagnostics.py', 'particle_sim/ros/processes.py',
    'particle_sim/transport/qos.py', 'particle_sim/transport/shards.py',
    'particle_sim/transport/frame_pipe.py', 'particle_sim/transport/worker.py',
    'particle_sim/transport/tuning.py', 'particle_sim/transport/topics.py',
    'curve_animator/loading.py', 'particle_sim/bag/types.py', 'particle_sim/transport/distro.py',
    'particle_sim/transport/shm_cleanup.py', 'particle_sim/ros/names.py',
    'particle_sim/ros/cli_help.py', 'particle_sim/ros/ros_args.py',
    'particle_sim/ros/name_clash.py', 'particle_sim/ros/launch_plan.py',
]


def test_mypy_is_clean_on_the_typed_modules():
    for path in TYPED:
        assert os.path.exists(os.path.join(REPO, path)), path
    out = subprocess.run([sys.executable, '-m', 'mypy', '--config-file', 'setup.cfg', *TYPED],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr

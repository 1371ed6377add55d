"""The console scripts (setup.py): import a node module, then run its ``main``.

A third-party package that is not installed (``rosbags`` for the recorder, ``PIL``, ``glfw``
...) ends the executable with one line naming the package and how to install it, and exit
status 2: never a traceback. The node modules import what they need at the top, so the import
here finds a missing package before anything starts; one imported later, while the node
starts, is caught the same way.
"""

import importlib
import os
import sys

from particle_sim.ros import deps

FIRST_PARTY = ('particle_sim', 'curve_animator')


def run(module: str) -> int:
    """``module``'s ``main()``, or 2 with one line on stderr when a package is missing."""
    prog = os.path.basename(sys.argv[0]) if sys.argv else module.rsplit('.', 1)[-1]
    try:
        return importlib.import_module(module).main()
    except ModuleNotFoundError as e:
        name = e.name or ''
        if not name or name.split('.')[0] in FIRST_PARTY:
            raise  # our own module is missing: a broken install, worth the traceback
        print(f'{prog}: error: {deps.missing_line(name)}', file=sys.stderr, flush=True)
        return 2


def simulator() -> int:
    return run('particle_sim.nodes.simulator')


def curve_animator() -> int:
    return run('curve_animator.node')


def viewer() -> int:
    return run('particle_sim.nodes.viewer')


def demo() -> int:
    return run('particle_sim.nodes.demo')


def recorder() -> int:
    return run('particle_sim.nodes.recorder')


def player() -> int:
    return run('particle_sim.nodes.player')

"""Install both Python packages, the ament index marker, package.xml, config and launch files."""

import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'particle_sim'


def tree(src):
    """(share destination, [files]) pairs for every folder under ``src``."""
    out = {}
    for path in glob.glob(os.path.join(src, '**', '*'), recursive=True):
        if os.path.isfile(path):
            dest = os.path.join('share', PACKAGE, os.path.dirname(path))
            out.setdefault(dest, []).append(path)
    return sorted(out.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    # Every layer of particle_sim, and curve_animator; benchmarks/ and test/ are not installed.
    packages=find_packages(include=['particle_sim', 'particle_sim.*', 'curve_animator']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        # *.py only: the launch/__pycache__ that running the file leaves breaks colcon build
        ('share/' + PACKAGE + '/launch', glob.glob('launch/*.py')),
    ] + tree('config'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='particle_sim developers',
    maintainer_email='particle-sim@example.com',
    description='A ROS 2 particle system: simulator, Bezier curve animator and OpenGL viewer.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            # each through nodes/entry.py: a missing package is one line, not a traceback
            'simulator = particle_sim.nodes.entry:simulator',
            'curve_animator = particle_sim.nodes.entry:curve_animator',
            'viewer = particle_sim.nodes.entry:viewer',
            'demo = particle_sim.nodes.entry:demo',
            'recorder = particle_sim.nodes.entry:recorder',
            'player = particle_sim.nodes.entry:player',
        ],
    },
)

"""Install both Python packages, the ament index marker, package.xml, config and launch files."""

import glob
import os

from setuptools import setup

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
    packages=['particle_sim', 'particle_sim.render', 'curve_animator'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', glob.glob('launch/*')),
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
            'simulator = particle_sim.simulator_node:main',
            'curve_animator = curve_animator.node:main',
            'viewer = particle_sim.viewer_node:main',
            'demo = particle_sim.demo:main',
            'recorder = particle_sim.recorder:main',
            'player = particle_sim.player:main',
            'bench = particle_sim.bench:main',
        ],
    },
)

"""How the simulator is sharded: one namespace, seed and share of the particles per shard.

The one description of the layout: ``particle_sim/ros/launch_plan.py`` builds the shards'
node plans from it for the launch file, the ``demo`` and the shard benchmark. Particles never
interact, so shard i runs in ``/shard<i>`` with its own seed; the setpoints and the scene stay
global by remapping, and the viewer draws the union of the shards' cloud topics (its panel
sets shard 0's parameters).
"""

from typing import List, Tuple

SHARED_TOPICS = ('setpoints/emitter', 'setpoints/attractor', 'setpoints/mass',
                 'setpoints/ejection', 'scene/markers')
SEED_BASE = 1000


def namespace(i: int) -> str:
    return f'shard{i}'


def seed(i: int) -> int:
    return SEED_BASE + i


def shares(total: int, shards: int) -> List[int]:
    """Particles of each shard for ``total`` in all: they add up to it (the first
    ``total % shards`` shards take one more), each at least 1."""
    base, extra = divmod(int(total), shards)
    return [max(1, base + (i < extra)) for i in range(shards)]


def topics(shards: int, name: str) -> List[str]:
    """Every shard's ``name`` (``particles/cloud``, ``particles/segments``), absolute."""
    return [f'/{namespace(i)}/{name}' for i in range(shards)]


def segment_topics(shards: int) -> List[str]:
    return topics(shards, 'particles/segments')


def cloud_topics(shards: int) -> List[str]:
    return topics(shards, 'particles/cloud')


def simulator_node(i: int) -> str:
    """The full name of shard i's simulator node."""
    return f'/{namespace(i)}/simulator'


def remaps() -> List[Tuple[str, str]]:
    """(from, to) pairs that keep a shard on the global setpoints and scene."""
    return [(t, '/' + t) for t in SHARED_TOPICS]

"""The recorder node's parameter table."""

from typing import List, Tuple

from particle_sim.ros.spec import Spec

# The cloud carries the particles at 22 B each; particles/segments (80 B) is recorded by name.
DEFAULT_TOPICS: List[str] = ['setpoints/emitter', 'setpoints/attractor', 'setpoints/mass',
                             'particles/cloud', 'scene/markers', 'curve/markers']

SPECS: Tuple[Spec, ...] = (
    Spec('topics', 'string[]', DEFAULT_TOPICS,
         'Topics to record; relative names resolve in the node namespace. Sharded '
         'simulators: list each shard, e.g. /shard0/particles/cloud.',
         read_only=True, name_kind='topic'),
    Spec('topic_types', 'string[]', [], "The type to record on topics the package does not "
         "publish, as 'TOPIC=pkg/msg/Type' (e.g. '/cmd=std_msgs/msg/String'); a listed "
         'topic with neither takes the type of its first publisher. Publishers of any other '
         'type are ignored and reported.', read_only=True),
    Spec('output', str, '', "Bag directory to create; '' means "
         'rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory.', read_only=True,
         allow_empty=True),
    Spec('storage', str, 'mcap', 'Storage plugin.', choices=('mcap', 'sqlite3'),
         read_only=True),
    Spec('compression', str, 'none', 'zstd compresses MCAP chunks of small messages '
         '(all messages for sqlite3); see compress_large.', choices=('none', 'zstd'),
         read_only=True),
    Spec('compress_large', bool, False, 'Also zstd the big messages (particles/cloud);'
         ' zstd keeps up only below about 50 MB/s on 2 cores.', read_only=True),
    Spec('chunk_size', int, 1 << 20, 'Small messages are batched into MCAP chunks of '
         'about this size; a message this big or bigger is a chunk of its own.',
         lo=1024, hi=1 << 30, units='bytes', read_only=True),
    Spec('flush_period', float, 1.0, 'Close the open chunk and flush (sqlite3: commit) '
         'this often; bounds what a SIGKILL loses.', lo=0.01, hi=3600.0, units='s'),
    Spec('max_queue_mb', float, 2048.0, 'Drop new messages (and count them) while the '
         'write queue holds more than this.', lo=1.0, hi=1e6, units='MB'),
    Spec('warn_lag', float, 1.0, 'Warn (diagnostics WARN) when a message waits longer '
         'than this between arrival and write.', lo=0.01, hi=3600.0, units='s'),
)

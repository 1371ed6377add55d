"""``player``: replay a rosbag2 bag's raw bytes on the original schedule, with recorded QoS.

``player --ros-args -p bag:=PATH`` (or ``player PATH``) publishes every message of the bag with
``publish(bytes)`` (no deserialization) at ``bag time / rate``; topics recorded from
transient-local publishers are replayed transient-local, so a viewer started later still gets
the scene. With ``player`` plus ``viewer`` a run replays without a simulator. The player exits
with status 0 when the bag is done (unless ``loop``), 1 when the bag turns out corrupt midway,
and 2 (one-line error) when it cannot be opened.

MCAP is read through :class:`particle_sim.bag.reader.BagReader`: every length is bounded by the
file, the summary's CRC is checked at start and every chunk's CRC as it is read. A corrupt
chunk is reported in one line with its file offset; playback stops there (status 1), or with
``skip_corrupt`` (``--skip-corrupt``) the chunk is skipped, reported, and the rest played (still
status 1). A message type is imported only from an installed ROS interface package.

Topics are published under their recorded names; move them with ``--ros-args -r old:=new``.
"""

import sys
import threading
import time

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rosbags.rosbag2.errors import ReaderError

from particle_sim.bag import ros as bag_ros
from particle_sim.bag.mcap_read import BagError, Corrupt, CorruptChunk
from particle_sim.bag.reader import BagReader
from particle_sim.bag.recover import check_bag
from particle_sim.bag.types import TypeRefused
from particle_sim.ros import params, ros_args
from particle_sim.ros.node_main import StartupError, run
from particle_sim.ros.player_params import SPECS


class Player(Node):
    """Publishes a bag's messages on their recorded schedule, in a thread of its own.

    ``bag_arg`` is the bag given on the command line (``player BAG``); ``-p bag:=`` wins.
    ``skip_corrupt`` (``--skip-corrupt``) forces the parameter of that name on.
    """

    def __init__(self, bag_arg=None, skip_corrupt=False):
        super().__init__('player')
        self.values = params.declare(self, SPECS)
        self._wake = threading.Event()  # a rate change (or the stop) cuts the pending wait
        params.install(self, SPECS, self.values, apply=lambda values, changed: self._wake.set())
        v = self.values
        path = v['bag'] or bag_arg
        if not path:
            raise StartupError('no bag given: use `player BAG` or -p bag:=BAG')
        self.path = path
        self.skip_corrupt = bool(v['skip_corrupt'] or skip_corrupt)
        self.skipped = []
        try:
            check_bag(path)
            self.reader = BagReader(path, self._skip if self.skip_corrupt else None)
            self.reader.open()
        except Corrupt as e:
            raise StartupError(f'cannot read bag: {e}; run `recorder --recover {path}`') \
                from None
        except (BagError, ReaderError, OSError) as e:
            raise StartupError(f'cannot read bag: {e}') from None
        conns = self.reader.connections
        if v['topics']:
            unknown = sorted(set(v['topics']) - {c.topic for c in conns})
            if unknown:
                raise StartupError(f"topics not in bag {path}: {', '.join(unknown)}")
            conns = [c for c in conns if c.topic in v['topics']]
        self.connections = conns
        self.pubs = {}
        self.latched = set()  # late subscribers get these anyway: never waited for
        for c in conns:
            if c.topic in self.pubs:
                continue
            try:
                cls = bag_ros.message_class(c.msgtype)
            except TypeRefused as e:
                raise StartupError(f'cannot play {c.topic}: {e}') from None
            qos = bag_ros.playback_qos(c.ext.offered_qos_profiles)
            self.pubs[c.topic] = self.create_publisher(cls, c.topic, qos)
            if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                self.latched.add(c.topic)
            self.get_logger().info(f'{c.topic} [{c.msgtype}] {c.msgcount} messages '
                                   f'({bag_ros.describe_qos(qos)})')
        self.published = 0
        self.max_late = 0.0  # s behind schedule, worst case (publish start - due time)
        self.failed = None
        self.done = threading.Event()
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._play, name='bag-player', daemon=True)
        self.thread.start()

    def _wait_for_subscribers(self):
        need = self.values['wait_for_subscribers']
        if need <= 0:
            return True
        self.get_logger().info(f'waiting for {need} subscriber(s) on every topic')
        while not self.stopping.is_set():
            if all(p.get_subscription_count() >= need for t, p in self.pubs.items()
                   if t not in self.latched):
                return True
            self.stopping.wait(0.02)
        return False

    def _skip(self, err):
        """``skip_corrupt``: one line per damaged chunk, then playback goes on."""
        self.skipped.append(err)
        self.get_logger().error(f'skipping {err}')

    def _play(self):
        try:
            if self._wait_for_subscribers():
                while not self.stopping.is_set():
                    self._play_once()
                    if not self.values['loop']:
                        break
            if self.skipped:
                self.failed = self.skipped[0]
        except CorruptChunk as e:
            self.failed = e
            self.get_logger().error(f'playback stopped: {e}; the messages before it were '
                                    'played (-p skip_corrupt:=true skips damaged chunks, '
                                    f'`recorder --recover {self.path}` keeps the intact ones)')
        except (BagError, ReaderError) as e:
            self.failed = e
            self.get_logger().error(f'playback of {self.path} stopped: {e}; run '
                                    f'`recorder --recover {self.path}`')
        except Exception as e:  # noqa: BLE001 - any other failure ends playback, status 1
            self.failed = e
            self.get_logger().error(f'playback of {self.path} stopped: {e}')
        finally:
            self.done.set()

    def _play_once(self):
        start = self.reader.metadata.start_time + int(self.values['start_offset'] * 1e9)
        rate = self.values['rate']
        t0_bag, t0_wall = start, time.monotonic_ns()
        pubs = self.pubs
        for conn, stamp, data in self.reader.messages(connections=self.connections,
                                                      start=start):
            while True:
                if self.values['rate'] != rate:  # re-anchor so a live change does not jump
                    now = time.monotonic_ns()
                    t0_bag += int((now - t0_wall) * rate)
                    t0_wall, rate = now, self.values['rate']
                due = t0_wall + (stamp - t0_bag) / rate
                wait = (due - time.monotonic_ns()) / 1e9
                woke = wait > 0 and self._wake.wait(wait)
                self._wake.clear()
                if self.stopping.is_set():
                    return
                if not woke:  # due now; else a new rate: the wait is computed again
                    break
            late = (time.monotonic_ns() - due) / 1e9
            pubs[conn.topic].publish(bytes(data))
            self.published += 1
            self.max_late = max(self.max_late, late)
        # Reliable subscribers get the tail before the player exits.
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=2.0))
        skipped = f', skipped {len(self.skipped)} corrupt chunks' if self.skipped else ''
        self.get_logger().info(f'played {self.published} messages{skipped}; worst lateness '
                               f'{self.max_late * 1e3:.1f} ms')

    def finish(self):
        self.stopping.set()
        self._wake.set()
        self.thread.join(5.0)
        self.reader.close()


def main(args=None):
    argv = list(sys.argv if args is None else args)
    plain, _ = ros_args.split(argv[1:])
    bag_arg = next((a for a in plain if not a.startswith('-')), None)
    skip = '--skip-corrupt' in plain
    holder = []

    def make():
        holder.append(Player(bag_arg, skip))
        return holder[-1]

    status = run(make, args=argv, on_stop=lambda node: node.finish(),
                 until=lambda node: node.done.is_set(), specs=SPECS, summary=__doc__,
                 usage='player [BAG] [--skip-corrupt] [--ros-args [-p NAME:=VALUE]... '
                 '[-r FROM:=TO]...]',
                 positional=1, options=('--skip-corrupt',))
    if holder and holder[0].failed is not None:
        return 1
    return status


if __name__ == '__main__':
    sys.exit(main())

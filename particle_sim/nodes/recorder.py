"""``recorder``: record topics to a rosbag2 bag (metadata.yaml v9, MCAP or sqlite3 storage).

Every recorded topic has one expected type: ``topic_types`` if it names the topic, else the
type the package's nodes publish there (:mod:`particle_sim.transport.topics`), else the type
of the first publisher seen (logged). The subscription has that type, so DDS never matches a
publisher of another type (Fast DDS matches on the type name; verified: such a writer delivers
nothing); each such publisher gets one warning naming both types and is counted in
``/diagnostics``. A topic that only ever had publishers of other types (or a type that is
refused) makes the recording incomplete: reported at the stop, exit status 3.

Subscriptions are ``raw=True``: the CDR bytes go into the bag untouched. Callbacks only queue
``(topic, receive time, publish time, bytes)``; :class:`particle_sim.bag.queue.QueuedWriter`'s
thread writes them and flushes about every ``flush_period`` seconds, so a SIGKILL loses at most
that much (``recorder --recover BAG`` repairs such a bag). SIGINT/SIGTERM stop the node, the
queue is drained and the bag is closed. A topic is subscribed once a publisher appears, with a
QoS matching the offered ones, which are stored in the bag with the type hash.

Diagnostics on ``/diagnostics`` (1 Hz): messages and MB written, queue depth, lag, drops.
``max_queue_mb`` must fit in the memory the process may still take (simulation/memory.py), at
start-up and on set; the default shrinks to half of that room on a machine where it does not
fit (logged), a value the user gave is refused. Names and types other hosts announce are
logged cut short.
``recorder --recover`` imports rclpy but never starts it, so it works without DDS.
"""

import os
import sys
import time

from rclpy.node import Node
from rclpy.parameter import Parameter

from particle_sim.bag import ros as bag_ros
from particle_sim.bag.mcap import BagWriter
from particle_sim.bag.queue import QueuedWriter
from particle_sim.bag.types import TypeRefused, split_type_name
from particle_sim.ros import params
from particle_sim.ros.diagnostics import Diagnostics
from particle_sim.ros.node_main import StartupError, run
from particle_sim.ros.recorder_params import SPECS
from particle_sim.simulation import memory
from particle_sim.transport.topics import expected_type
from particle_sim.wire.reports import shorten

INCOMPLETE = 3  # exit status: some topic could not be recorded (docs/bag.md)
DEFAULT_QUEUE_MB = next(s.default for s in SPECS if s.name == 'max_queue_mb')


def queue_problem(max_queue_mb, held=0, room=None):
    """Why a write queue of ``max_queue_mb`` MB does not fit in the memory this process may
    still take (``held`` bytes of it queued already; ``room`` as :func:`memory.headroom` gives
    it, read when None), or None: a queue the machine cannot hold would end in the kernel's
    OOM killer instead of counted drops."""
    need = int(max_queue_mb * 1e6)
    return memory.room_problem(
        f'max_queue_mb {max_queue_mb:g} would let the write queue hold {need} bytes, so the '
        'recorder would run out of memory before it drops messages', need, held, room)


def fitting_queue_mb(requested, default, room=None):
    """(queue bound in MB, note or None): ``requested`` itself, except that the default shrinks
    to half the room left (:func:`memory.headroom`) where it does not fit, so the recorder
    starts with its defaults on a small machine. A value the user chose is kept (and refused
    if it does not fit)."""
    if requested != default:
        return requested, None
    room = room if room is not None else memory.headroom()
    if not queue_problem(requested, room=room):
        return requested, None
    free, limit = room
    mb = max(1.0, float(int(free / 2e6)))
    return mb, (f'max_queue_mb: the default {default:g} MB does not fit in the room {limit} '
                f'leaves ({int(free)} bytes); using {mb:g} MB')


def default_output():
    return time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


class Recorder(Node):
    """Subscribes to ``topics`` as their publishers appear and queues every message."""

    def __init__(self):
        super().__init__('recorder')
        self.values = params.declare(self, SPECS)
        self.queue = None
        params.install(self, SPECS, self.values, validate=self._validate, apply=self._apply)
        v = self.values
        mb, note = fitting_queue_mb(v['max_queue_mb'], DEFAULT_QUEUE_MB)
        if note:
            self.get_logger().info(note)
            self.set_parameters([Parameter('max_queue_mb', value=mb)])
        problem = queue_problem(v['max_queue_mb'])
        if problem:
            raise StartupError(problem)
        if not v['topics']:
            raise StartupError('topics is empty: nothing to record')
        self.wanted = {self.resolve_topic_name(t): t for t in v['topics']}
        self.expected = self._expected_types(v['topic_types'])
        self.foreign = {}      # (topic, publisher gid, type) -> its node, for each one seen
        self._unnamed = {}     # same keys -> when first seen (its node name may come later)
        self.matched = set()   # topics that had a publisher of the expected type
        self.refused = {}      # topic -> why it cannot be recorded
        self._warned = set()
        out = os.path.abspath(v['output'] or default_output())
        if os.path.exists(out):
            raise StartupError(f'output {out} exists already; choose another path')

        def make_writer():
            w = BagWriter(out, storage=v['storage'], compression=v['compression'],
                          chunk_size=v['chunk_size'], compress_large=v['compress_large'])
            w.open()
            return w

        self.queue = QueuedWriter(make_writer, v['flush_period'],
                                  int(v['max_queue_mb'] * 1e6))
        try:
            self.queue.start()
        except Exception as e:  # noqa: BLE001 - any open failure is a start-up error
            raise StartupError(f'cannot create bag {out}: {e}') from None
        self.output = out
        self.subs = {}
        self._last_warn = 0.0
        self.diagnostics = Diagnostics(self)
        self.create_timer(0.5, self._discover)
        self.create_timer(1.0, self._report)
        self.get_logger().info(f"recording {', '.join(self.wanted)} to {out} "
                               f"({v['storage']}, compression {v['compression']})")
        self._discover()

    def _validate(self, candidate, changed):
        """On set: a larger write queue must fit in memory (what it holds now counts as had)."""
        if 'max_queue_mb' not in changed:
            return None
        held = self.queue.backlog_bytes if self.queue is not None else 0
        return queue_problem(changed['max_queue_mb'], held)

    def _apply(self, values, changed):
        """Post set: the writer thread reads these at its next message."""
        if self.queue is None:  # the start-up shrink of the default queue bound
            return
        if 'flush_period' in changed:
            self.queue.flush_period = float(values['flush_period'])
        if 'max_queue_mb' in changed:
            self.queue.max_queue_bytes = int(values['max_queue_mb'] * 1e6)

    def _expected_types(self, items):
        """{resolved topic: (type, where it comes from)} from ``topic_types`` and the package's
        topic table; other topics are decided by their first publisher."""
        given = {}
        for item in items:
            topic, sep, msgtype = item.partition('=')
            try:
                if not sep or not topic.strip():
                    raise TypeRefused(f"{item!r} is not 'TOPIC=pkg/msg/Type'")
                split_type_name(msgtype.strip())
            except TypeRefused as e:
                raise StartupError(f'topic_types: {e}') from None
            name = self.resolve_topic_name(topic.strip())
            if name not in self.wanted:
                raise StartupError(f'topic_types names {name}, which is not in topics')
            given[name] = (msgtype.strip(), 'topic_types')
        out = {}
        for topic in self.wanted:
            if topic in given:
                out[topic] = given[topic]
            elif expected_type(topic):
                out[topic] = (expected_type(topic), "the package's topic table")
        return out

    def _warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _discover(self):
        """Every 0.5 s: pick up new publishers, subscribe, and report ones of another type."""
        for topic in self.wanted:
            if topic in self.refused:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if topic not in self.expected:
                kinds = sorted({i.topic_type for i in infos})
                if len(kinds) > 1:
                    shown = ', '.join(shorten(k) for k in kinds[:5])  # names from the graph
                    self._warn_once(('several', topic), (
                        f"publishers of several types on {topic} ({shown}): not "
                        'recording it until one type is left; name one with -p '
                        f'"topic_types:=[{topic}=pkg/msg/Type]"'))
                    continue
                if not kinds:
                    continue
                try:
                    split_type_name(kinds[0])
                except TypeRefused as e:
                    self._refuse(topic, str(e))
                    continue
                self.expected[topic] = (kinds[0], 'its first publisher')
                self.get_logger().info(f'{topic}: recording type {shorten(kinds[0])}, taken '
                                       'from its first publisher (set topic_types to choose)')
            msgtype, origin = self.expected[topic]
            good = []
            for i in infos:
                if i.topic_type == msgtype:
                    good.append(i)
                    continue
                key = (topic, bytes(i.endpoint_gid), i.topic_type)
                if key in self.foreign:
                    continue
                # Discovery may name the node only a moment later: wait up to 2 s for it.
                first = self._unnamed.setdefault(key, time.monotonic())
                unknown = i.node_name.startswith('_NODE_NAME_UNKNOWN')
                if unknown and time.monotonic() - first < 2.0:
                    continue
                node = 'unknown node' if unknown else \
                    f"node {shorten(i.node_namespace.rstrip('/') + '/' + i.node_name)}"
                self.foreign[key] = node
                self.get_logger().warning(
                    f'ignoring a publisher of {shorten(i.topic_type)} on {topic} ({node}): this '
                    f'topic records {msgtype} (from {origin}); its messages are not recorded')
            if good:
                self.matched.add(topic)
                if topic not in self.subs:
                    self._subscribe(topic, msgtype, good)

    def _refuse(self, topic, why):
        why = shorten(why, 300)  # it may quote a type name another host announced
        self.refused[topic] = why
        self.get_logger().error(f'cannot record {topic}: {why}')

    def _subscribe(self, topic, msgtype, infos):
        offers = [bag_ros.to_bag_qos(i.qos_profile) for i in infos]
        thash = next((h for h in (bag_ros.hash_text(i.topic_type_hash) for i in infos)
                      if h), '')
        try:
            cls = bag_ros.message_class(msgtype)  # checked: never imports what a name says
        except TypeRefused as e:
            self._refuse(topic, str(e))
            return
        msgdef, thash = bag_ros.type_description(msgtype, thash)
        qos = bag_ros.subscription_qos(offers)
        self.queue.add_topic(topic, msgtype, msgdef, thash, offers)
        put = self.queue.put

        def on_message(data, info, _topic=topic):
            recv = info.get('received_timestamp') or time.time_ns()
            put(_topic, recv, info.get('source_timestamp') or recv, data)

        self.subs[topic] = self.create_subscription(cls, topic, on_message, qos, raw=True)
        self.get_logger().info(f'recording {topic} [{shorten(msgtype)}] '
                               f'({bag_ros.describe_qos(qos)})')

    def _report(self):
        q = self.queue
        behind = q.lag > self.values['warn_lag'] or q.dropped_msgs > 0
        if q.error is not None:
            level, text = 'error', f'writer failed: {q.error}'
        elif behind:
            level, text = 'warn', (
                f'falling behind: lag {q.lag:.2f} s, {q.backlog_bytes / 1e6:.0f} MB queued, '
                f'{q.dropped_msgs} dropped')
        elif self.foreign or self.refused:
            # each was warned about once, when it appeared: no repeated log line
            level, text = 'warn', (f'{len(self.foreign)} publishers of another type ignored, '
                                   f'{len(self.refused)} topics refused')
        else:
            level, text = 'ok', 'recording'
        if (q.error is not None or behind) and time.monotonic() - self._last_warn > 5.0:
            self._last_warn = time.monotonic()
            self.get_logger().warning(text)
        pairs = {'messages_written': q.written_msgs,
                 'mb_written': f'{q.written_bytes / 1e6:.1f}',
                 'queue_depth': q.backlog_msgs,
                 'queue_mb': f'{q.backlog_bytes / 1e6:.1f}',
                 'lag_s': f'{q.lag:.3f}', 'max_lag_s': f'{q.max_lag:.3f}',
                 'dropped': q.dropped_msgs,
                 'topics_recorded': sum(1 for s in self.subs.values() if s),
                 'wrong_type_publishers': len(self.foreign),
                 'output': self.output}
        for topic, types in sorted(self._foreign_by_topic().items()):
            pairs[f'wrong_type {topic}'] = ', '.join(types)
        self.diagnostics.publish(f'{self.get_name()}: bag', self.output, level, text,
                                 pairs.items())

    def _foreign_by_topic(self):
        out = {}
        for topic, _gid, msgtype in self.foreign:
            out.setdefault(topic, set()).add(msgtype)
        return {t: sorted(v) for t, v in out.items()}

    def incomplete(self):
        """{topic: why} for topics that could not be recorded: refused, or only publishers
        of other types ever seen."""
        out = dict(self.refused)
        for topic, types in self._foreign_by_topic().items():
            if topic not in self.matched and topic not in out:
                out[topic] = (f"only publishers of {', '.join(types)} were seen, none of "
                              f'{self.expected[topic][0]}')
        return out

    def finish(self):
        """Stop taking messages, write what is queued, close the bag."""
        for sub in self.subs.values():
            if sub is not None:
                self.destroy_subscription(sub)
        self.subs = {}
        q = self.queue
        ok = q.close(timeout=120.0)
        log = self.get_logger()
        if q.error is not None or not ok:
            log.error(f'bag {self.output} not closed cleanly: {q.error or "timeout"}; '
                      f'run `recorder --recover {self.output}`')
        else:
            log.info(f'closed {self.output}: {q.written_msgs} messages, '
                     f'{q.written_bytes / 1e6:.1f} MB, {q.dropped_msgs} dropped, '
                     f'max lag {q.max_lag:.3f} s')
        for topic, why in sorted(self.incomplete().items()):
            log.error(f'incomplete recording: nothing recorded on {topic}: {why}')


RECOVER_NOTE = ('recorder --recover BAG_DIR [BAG_DIR...] repairs bags whose recorder was '
                'killed (no DDS needed).')


def recover_main(paths):
    """``recorder --recover BAG...``: exit 0 when every bag was recovered, else 2."""
    from particle_sim.bag.recover import BagError, recover

    if not paths:
        print('usage: recorder --recover BAG_DIR [BAG_DIR...]', file=sys.stderr)
        return 2
    status = 0
    for path in paths:
        try:
            print(recover(path))
        except (BagError, OSError) as e:
            print(f'recorder: error: cannot recover {path}: {e}', file=sys.stderr)
            status = 2
    return status


def main(args=None):
    argv = list(sys.argv if args is None else args)
    if '--recover' in argv:
        i = argv.index('--recover')
        paths = [a for a in argv[i + 1:] if not a.startswith('-')]
        return recover_main(paths)
    holder = []

    def make():
        holder.append(Recorder())
        return holder[-1]

    status = run(make, args=argv, on_stop=lambda node: node.finish(),
                 until=lambda node: node.queue.error is not None, profile='reader',
                 specs=SPECS, summary=__doc__, notes=RECOVER_NOTE)
    if holder and holder[0].queue.error is not None:
        return 1
    if status == 0 and holder and holder[0].incomplete():
        return INCOMPLETE
    return status


if __name__ == '__main__':
    sys.exit(main())

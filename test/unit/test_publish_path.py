"""The simulator's publish path: reused CDR frames, the sender thread,
bounded catch-up pacing and the malloc thresholds."""

import resource
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from particle_sim.simulation.pacing import schedule
from particle_sim.transport.frame_pipe import FramePipe
from particle_sim.wire import segment_frame
from particle_sim.wire.markers import decode_marker_array, encode_segments
from particle_sim.wire.segment_frame import SegmentFrame


@pytest.mark.parametrize('frame_id', ['', 'm', 'map', 'odom_', 'base_link', 'world_abcd'])
@pytest.mark.parametrize('n', [0, 1, 7, 1000])
def test_frame_bytes_equal_a_fresh_encode(n, frame_id):
    rng = np.random.default_rng(n)
    seg = rng.standard_normal((n, 2, 3))
    col = rng.random((n, 2, 4)).astype(np.float32)
    f = SegmentFrame(n, frame_id, 'segments', 0.05)
    f.points[:] = seg
    f.colors[:] = col
    f.set_stamp(1234, 567890)
    want = encode_segments(seg, col, frame_id, (1234, 567890), 'segments', 0.05)
    assert f.buffer.tobytes() == want
    if n:
        assert f.points.ctypes.data % 8 == 0  # doubles on 8-byte boundaries in memory
        assert np.shares_memory(f.points, f.buffer) and np.shares_memory(f.colors, f.buffer)


def test_frame_reuse_keeps_a_matching_layout_and_rebuilds_otherwise():
    f = segment_frame.reuse(None, 10, 'map', 'segments', 0.02)
    assert segment_frame.reuse(f, 10, 'map', 'segments', 0.02) is f
    for changed in [(11, 'map', 'segments', 0.02), (10, 'odom', 'segments', 0.02),
                    (10, 'map', 'segments', 0.03)]:
        g = segment_frame.reuse(f, *changed)
        assert g is not f and len(decode_marker_array(g.buffer)[0].points) == 2 * changed[0]


class _Sender:
    """Records what it was sent; blocks while ``gate`` is clear."""

    def __init__(self):
        self.sent = []
        self.gate = threading.Event()
        self.gate.set()
        self.busy = threading.Event()  # set once a send has started

    def __call__(self, buf):
        self.busy.set()
        self.gate.wait(5)
        self.sent.append(int.from_bytes(bytes(buf[8:12]), 'little'))  # the stamp's seconds


def _pipe(send, **kw):
    return FramePipe(send, segment_frame.reuse, **kw)


def _frame(pipe, stamp):
    f = pipe.acquire(3)
    f.set_stamp(stamp, 0)
    return f


def test_pipe_sends_in_order_the_newest_wins_and_three_frames_recycle():
    send = _Sender()
    pipe = _pipe(send)
    seen = set()
    for k in range(200):
        f = _frame(pipe, k)
        seen.add(id(f))
        pipe.submit(f)
    pipe.stop()  # sends what is waiting first
    stats = pipe.take_stats()
    assert send.sent == sorted(send.sent) and send.sent[-1] == 199, 'in order, newest last'
    assert stats.sent == len(send.sent) and stats.sent + stats.superseded == 200
    assert len(seen) <= 3  # frames come back to the pool; nothing is allocated per step


def test_a_stuck_sender_never_makes_the_stepper_wait_and_gets_the_newest_frame_next():
    send = _Sender()
    send.gate.clear()  # the sender is stuck on the first frame
    pipe = _pipe(send)
    pipe.submit(_frame(pipe, 1))
    assert send.busy.wait(5)
    t0 = time.monotonic()
    for k in range(2, 12):  # ten more steps while the first frame is still going out
        pipe.submit(_frame(pipe, k))
    assert time.monotonic() - t0 < 0.5, 'acquire or submit waited for the sender'
    assert pipe.waiting == 1
    send.gate.set()
    pipe.stop()
    assert send.sent == [1, 11]  # the stuck frame, then the newest: no backlog
    stats = pipe.take_stats()
    assert stats.superseded == 9 and stats.skipped == 0


def test_a_kept_frame_is_never_superseded_and_a_full_pool_skips():
    send = _Sender()
    send.gate.clear()
    pipe = _pipe(send)
    pipe.submit(_frame(pipe, 1))
    assert send.busy.wait(5)
    pipe.submit(_frame(pipe, 2), keep=True)  # the frame that shows a service request
    pipe.submit(_frame(pipe, 3))
    assert pipe.acquire(3) is None, 'sending, kept and newest: every frame is in flight'
    send.gate.set()
    pipe.stop()
    assert send.sent == [1, 2, 3]
    assert pipe.take_stats().skipped == 1


def test_pipe_reports_a_failed_send_and_keeps_going():
    errors = []
    calls = []

    def send(buf):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError('boom')

    pipe = _pipe(send, on_error=errors.append)
    for k in range(3):
        pipe.submit(_frame(pipe, k))
        while pipe.waiting:
            time.sleep(0.001)
    pipe.stop()
    assert len(calls) == 3 and [str(e) for e in errors] == ['boom']
    stats = pipe.take_stats()
    assert stats.failed == 1 and stats.sent == 2


def test_a_frame_that_cannot_be_built_leaves_the_pool_whole():
    def make(frame, n):
        if n > 50:
            raise MemoryError(f'{n} particles')
        return segment_frame.reuse(frame, n)

    sent = []
    pipe = FramePipe(lambda buf: sent.append(len(buf)), make)
    for n in (20, 100, 100, 100, 100, 2):
        try:
            f = pipe.acquire(n)
        except MemoryError:
            continue
        pipe.submit(f)
        while pipe.waiting:
            time.sleep(0.001)
    for _ in range(5):  # every slot came back: a full pool is still there
        frames = [pipe.acquire(2) for _ in range(3)]
        assert all(f is not None for f in frames)
        for f in frames:
            pipe.release(f)
    pipe.stop()
    assert len(sent) == 2


def test_dropped_free_frames_are_built_again_when_needed():
    pipe = _pipe(lambda buf: None)
    f = pipe.acquire(5)
    pipe.release(f)
    pipe.drop_free()
    g = pipe.acquire(5)
    assert g is not f and len(decode_marker_array(g.buffer)[0].points) == 10
    pipe.stop()


def test_schedule_on_time_late_and_overloaded():
    p = 0.125  # binary-exact times
    assert schedule(1.0, 1.0, p) == (0, 1.125)
    # 2.5 periods late: nothing dropped, the next step is already due (catching up).
    assert schedule(1.3125, 1.0, p) == (0, 1.125)
    # 10 periods late: all but MAX_CATCH_UP (3) are dropped, then 3 more steps back to back.
    now = 2.25
    skip, due = schedule(now, 1.0, p)
    assert (skip, due) == (7, 2.0)
    steps = 0
    while due <= now:
        skip, due = schedule(now, due, p)
        assert skip == 0
        steps += 1
    assert steps == 3 and due == now + p
    # A lowered rate (the due time far ahead) never waits out the old period.
    assert schedule(1.0, 5.0, p) == (0, 1.125)


_FAULTS = r'''
import resource, sys
from particle_sim.transport.malloc_tuning import keep_frame_buffers
ok = keep_frame_buffers()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for k in range(30):
    # A raw take holds two frame-sized buffers (rmw's and the bytes), then frees both.
    a = bytearray(24 << 20)
    a[::4096] = b'\x01' * len(a[::4096])
    b = bytearray(24 << 20)
    b[::4096] = b'\x01' * len(b[::4096])
    del a, b
after = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
print(ok, after - before)
'''


def test_frame_sized_buffers_are_reused_not_faulted_in_each_time():
    out = subprocess.run([sys.executable, '-c', _FAULTS], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[0] == 'True', 'glibc refused the thresholds'
    faults = int(out[1])
    per_buffer = (24 << 20) // resource.getpagesize()
    # glibc's own thresholds trim the 48 MB heap top and fault it back in, again and again
    # (about 74k faults here); kept, the two buffers fault in once (about 12k).
    assert faults < 4 * per_buffer, f'{faults} page faults for 30 frames'

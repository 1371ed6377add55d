"""A step written straight into a cloud frame (``ParticleSystem.step(compact=...)``) gives the
same bytes and the same state as a full step followed by the cloud encode, with either backend;
after it, the segments rebuilt for a frozen frame, a burst and a resize stay right."""

import numpy as np
import pytest

from particle_sim.core import colors, quantize
from particle_sim.core.backend import numba_available
from particle_sim.core.sim_params import SimParams
from particle_sim.core.system import ParticleSystem
from particle_sim.wire.cloud import CloudFrame

BACKENDS = ['numpy'] + (['numba'] if numba_available() else [])
N = 3000
PARAMS = SimParams(obstacle_centers=[[-1.2, 0.0, 1.6], [0.8, 1.0, 1.0]],
                   obstacle_radii=[0.55, 0.45], collision_detection='continuous',
                   lifetime_min=5, lifetime_max=12, wind=[0.4, 0.0, 0.0], far_distance=1e5)


def pair(backend):
    """Two identical systems; a few particles move 3 km/s, beyond the int16 range per step."""
    systems = [ParticleSystem(N, PARAMS, seed=7, backend=backend) for _ in range(2)]
    for ps in systems:
        v = ps.v.copy()
        v[:5] = [3000.0, -2500.0, 100.0]
        ps.set_state(v=v)
    return systems


def data(frame):
    return frame.buffer[frame.data_offset:frame.data_offset + 22 * N].tobytes()


def encoded(ps, frame, mode='age'):
    """The cloud encode of ``ps``'s segments into ``frame`` (``mode`` colours)."""
    rows = colors.color_rows(mode, age=ps.age, life=ps.life, v=ps.v, m=ps.m,
                             speed_scale=8.0, mass_range=(0.7, 1.3))
    return quantize.encode_points(ps.segments, frame.head, frame.disp, frame.rgb, rows,
                                  colors.PACKED_LUT, colors.PACKED_UNIFORM)


def painted(ps, frame):
    rows = colors.color_rows('age', age=ps.age, life=ps.life, v=ps.v, m=ps.m)
    quantize.paint_points(frame.rgb, rows, colors.PACKED_LUT, colors.PACKED_UNIFORM)
    return ps.clamped


@pytest.mark.parametrize('mode', colors.COLOR_MODES + ('painted apart',))
@pytest.mark.parametrize('backend', BACKENDS)
def test_compact_steps_give_the_encoded_bytes_and_the_same_state(backend, mode):
    """The points and, with ``paint``, the colours a compact step writes are the bytes of a
    full step and the encoder, in every colour mode ('painted apart': age colours added after
    the step)."""
    full, compact = pair(backend)
    a, b = CloudFrame(N), CloudFrame(N)
    respawned = clamped = 0
    for step in range(30):
        full.step()
        if mode == 'painted apart':
            compact.step(compact=(b.head, b.disp))
            got_a, got_b = encoded(full, a), painted(compact, b)
        else:
            compact.step(compact=(b.head, b.disp),
                         paint=colors.Paint(b.rgb, mode, 8.0, (0.7, 1.3)))
            assert compact.painted is not None and compact.painted.rgb is b.rgb
            got_a, got_b = encoded(full, a, mode), compact.clamped
        assert compact.compact is not None and compact.compact[0] is b.head
        assert got_a == got_b, f'step {step}: clamped counts differ'
        assert data(a) == data(b), f'step {step}: the cloud bytes differ'
        np.testing.assert_array_equal(compact.x, full.x)
        np.testing.assert_array_equal(compact.v, full.v)
        np.testing.assert_array_equal(compact.life, full.life)
        respawned += compact.respawn_count
        clamped += got_b
    assert respawned > N and clamped >= 5  # respawns and overflowing displacements were seen


@pytest.mark.parametrize('backend', BACKENDS)
def test_segments_after_a_compact_step_are_rebuilt_within_the_quantum(backend):
    full, compact = pair(backend)
    b = CloudFrame(N)
    for _ in range(3):
        full.step()
        compact.step(compact=(b.head, b.disp))
    out = np.full((N, 2, 3), np.nan)
    compact.use_segments(out)
    assert compact.segments is out and compact.compact is None
    np.testing.assert_array_equal(out[:, 1], full.segments[:, 1])  # the ends are the state
    small = np.abs(full.segments[:, 1] - full.segments[:, 0]).max(axis=1) < 32.0
    assert small.sum() >= N - 10
    err = np.abs(out[small, 0] - full.segments[small, 0])
    assert err.max() <= 0.5e-3 + 1e-6  # within half a millimetre
    if backend == 'numba':  # its compact step wrote no segments: these were rebuilt
        assert err.max() > 1e-5


@pytest.mark.parametrize('backend', BACKENDS)
def test_a_burst_after_a_compact_step_reaches_the_cloud_points(backend):
    full, compact = pair(backend)
    a, b = CloudFrame(N), CloudFrame(N)
    full.step()
    compact.step(compact=(b.head, b.disp), paint=colors.Paint(b.rgb, 'speed'))
    for ps in (full, compact):
        ps.burst(200, [0.0, 0.0, 3.0], [0.0, 0.0, 3.0], 1.5)
    encoded(full, a, 'speed')
    assert data(a) == data(b)  # the burst's points and colours reached the frame
    hit = np.all(b.head == np.float32([0.0, 0.0, 3.0]), axis=1)
    assert hit.sum() >= 200 and not b.disp[hit].any()


@pytest.mark.parametrize('backend', BACKENDS)
def test_a_resize_after_a_compact_step_keeps_whole_segments(backend):
    full, compact = pair(backend)
    b = CloudFrame(N)
    full.step()
    compact.step(compact=(b.head, b.disp))
    for ps in (full, compact):
        ps.resize(N // 2)
    assert compact.compact is None
    np.testing.assert_array_equal(compact.segments[:, 1], full.segments[:, 1])
    small = np.abs(full.segments[:, 1] - full.segments[:, 0]).max(axis=1) < 32.0
    np.testing.assert_allclose(compact.segments[small, 0], full.segments[small, 0],
                               atol=0.5e-3 + 1e-6, rtol=0)


@pytest.mark.parametrize('backend', BACKENDS)
def test_compact_steps_leave_the_last_segments_frame_alone(backend):
    """The segments buffer of the last full step may be a frame still being sent: compact
    steps, their respawns and a burst never write into it."""
    ps = pair(backend)[0]
    frame = np.zeros((N, 2, 3))
    ps.step(out=frame)
    before = frame.copy()
    b = CloudFrame(N)
    respawned = 0
    for _ in range(6):
        ps.step(compact=(b.head, b.disp))
        respawned += ps.respawn_count
    ps.burst(100, [0.0, 0.0, 3.0], [0.0, 0.0, 3.0], 1.5)
    assert respawned > 0
    np.testing.assert_array_equal(frame, before)

"""Physics core: single steps against hand-computed values, bounces, respawn, backends."""

import numpy as np
import pytest

from particle_sim.core.backend import numba_available
from particle_sim.core.forces import attractor_force, drag_force, make_deriv
from particle_sim.core.integrate import euler_step
from particle_sim.core.limits import MIN_MASS_FRACTION
from particle_sim.core.sim_params import SimParams
from particle_sim.core.system import ParticleSystem

BACKENDS = ['numpy'] + (['numba'] if numba_available() else [])
FAR = 1e6  # keep the far-distance respawn out of single-particle tests


def one(params, x, v, m=1.0, backend='numpy', life=10**6):
    ps = ParticleSystem(1, params, seed=0, backend=backend)
    ps.set_state(x=[x], v=[v], m=[m], life=[life])
    return ps


def calm(**kw):
    base = dict(k1=0.0, k2=0.0, wind=(0, 0, 0), far_distance=FAR, capture_radius=0.0,
                attractor=(100.0, 0, 0), dt=0.1)
    base.update(kw)
    return SimParams(**base)


@pytest.mark.parametrize('backend', BACKENDS)
def test_attractor_pull_single_step(backend):
    # r = 2, k1 = 4: |a| = k1 / r^2 = 1 m/s^2 toward +x. Euler moves x with the old v (= 0).
    ps = one(calm(k1=4.0, attractor=(2.0, 0, 0)), (0, 0, 0), (0, 0, 0), m=3.0, backend=backend)
    ps.step()
    np.testing.assert_allclose(ps.v[0], [0.1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(ps.x[0], [0, 0, 0], atol=1e-15)
    ps.step()
    np.testing.assert_allclose(ps.x[0], [0.01, 0, 0], atol=1e-15)
    np.testing.assert_allclose(ps.v[0], [0.2, 0, 0], atol=1e-15)  # still from r = 2
    ps.step()  # now r = 1.99: a = 4 / 1.99^2
    np.testing.assert_allclose(ps.v[0], [0.2 + 0.1 * 4 / 1.99 ** 2, 0, 0], rtol=1e-14)
    np.testing.assert_allclose(ps.x[0], [0.03, 0, 0], rtol=1e-14)


@pytest.mark.parametrize('backend', BACKENDS)
def test_drag_pulls_velocity_toward_wind(backend):
    # a = -k2 (v - w) / m = -0.25 * ((1, 0, 0) - (0, 1, 0))
    ps = one(calm(k2=0.5, wind=(0, 1, 0)), (0, 0, 0), (1, 0, 0), m=2.0, backend=backend)
    ps.step()
    np.testing.assert_allclose(ps.v[0], [1 - 0.025, 0.025, 0], rtol=1e-14)
    np.testing.assert_allclose(ps.x[0], [0.1, 0, 0], rtol=1e-14)


@pytest.mark.parametrize('backend', BACKENDS)
def test_free_particle_under_drag_follows_euler_recurrence(backend):
    # v_n = (1 - k2 dt / m)^n v_0 and x_n = x_0 + dt * sum(v_0 .. v_(n-1))
    k2, dt, m, v0 = 0.3, 0.05, 1.5, np.array([2.0, -1.0, 0.5])
    ps = one(calm(k2=k2, dt=dt), (1, 2, 3), v0, m=m, backend=backend)
    q = 1 - k2 * dt / m
    for _ in range(40):
        ps.step()
    np.testing.assert_allclose(ps.v[0], v0 * q ** 40, rtol=1e-12)
    np.testing.assert_allclose(ps.x[0], [1, 2, 3] + dt * v0 * (1 - q ** 40) / (1 - q),
                               rtol=1e-12)


def test_forces_accumulate_and_solver_takes_any_derivative():
    p = calm(k1=2.0, k2=1.0, wind=(1, 0, 0), attractor=(0, 0, 1.0))
    x = np.zeros((3, 1))
    v = np.zeros((3, 1))
    m = np.array([2.0])
    f = np.zeros((3, 1))
    attractor_force(x, v, m, p, f)
    np.testing.assert_allclose(f[:, 0], [0, 0, 2.0 * 2.0])  # k1 m / r^2, r = 1
    drag_force(x, v, m, p, f)
    np.testing.assert_allclose(f[:, 0], [1.0, 0, 4.0])  # + k2 (w - v)
    xdot, vdot = make_deriv(m, p)(x, v)
    np.testing.assert_allclose(vdot[:, 0], [0.5, 0, 2.0])
    # the solver is generic: here a harmonic oscillator
    y = euler_step(lambda a, b: (b, -a), (np.array([1.0]), np.array([0.0])), 0.5)
    np.testing.assert_allclose(y, ([1.0], [-0.5]))


SPHERE = dict(obstacle_centers=[[0, 0, 0]], obstacle_radii=[1.0])


@pytest.mark.parametrize('backend', BACKENDS)
@pytest.mark.parametrize('mode', ['push_out', 'inward_only'])
def test_bounce_reverses_normal_scales_by_c_keeps_tangent(backend, mode):
    c = 0.5
    v0 = np.array([-1.0, 0.5, 0.0])
    ps = one(calm(restitution=c, collision_mode=mode, **SPHERE), (1.05, 0, 0), v0,
             backend=backend)
    ps.step()
    x1 = np.array([1.05, 0, 0]) + 0.1 * v0  # inside: |x1| < 1
    n = x1 / np.linalg.norm(x1)
    vn, vt = (v0 @ n) * n, v0 - (v0 @ n) * n
    np.testing.assert_allclose(ps.v[0], vt - c * vn, rtol=1e-13)
    np.testing.assert_allclose(ps.v[0] - (ps.v[0] @ n) * n, vt, atol=1e-14)
    np.testing.assert_allclose(ps.v[0] @ n, -c * (v0 @ n), rtol=1e-13)
    if mode == 'push_out':
        assert np.linalg.norm(ps.x[0]) > 1.0
        np.testing.assert_allclose(ps.x[0] / np.linalg.norm(ps.x[0]), n, rtol=1e-12)
    else:
        np.testing.assert_allclose(ps.x[0], x1, rtol=1e-14)


@pytest.mark.parametrize('backend', BACKENDS)
def test_outward_particle_inside_is_left_alone_in_inward_only(backend):
    ps = one(calm(collision_mode='inward_only', **SPHERE), (0.5, 0, 0), (1, 0, 0),
             backend=backend)
    ps.step()
    np.testing.assert_allclose(ps.v[0], [1, 0, 0])
    np.testing.assert_allclose(ps.x[0], [0.6, 0, 0])


@pytest.mark.parametrize('backend', BACKENDS)
@pytest.mark.parametrize('detection', ['discrete', 'continuous'])
def test_push_out_leaves_no_particle_inside(backend, detection):
    centers = np.array([[0, 0, 0], [2.5, 0, 0], [0, 2.0, 0.3]])  # apart: one pass suffices
    radii = np.array([1.0, 0.7, 0.5])
    p = SimParams(k1=0.0, k2=0.0, obstacle_centers=centers, obstacle_radii=radii, dt=0.05,
                  far_distance=FAR, collision_detection=detection, ejection_spread=0.0)
    ps = ParticleSystem(5000, p, seed=4, backend=backend)
    rng = np.random.default_rng(1)
    ps.set_state(x=rng.uniform(-2, 2.5, (5000, 3)), v=rng.normal(0, 3, (5000, 3)),
                 life=10**6)
    for _ in range(3):
        ps.step()
        d = np.linalg.norm(ps.x[:, None, :] - centers[None], axis=2)
        assert (d >= radii).all(), 'a particle is inside a sphere after push_out'


@pytest.mark.parametrize('backend', BACKENDS)
def test_zero_spheres_are_allowed(backend):
    ps = ParticleSystem(100, SimParams(), seed=1, backend=backend)
    ps.step()
    assert np.isfinite(ps.segments).all()


@pytest.mark.parametrize('backend', BACKENDS)
def test_continuous_detection_stops_tunnelling(backend):
    # 20 m/s for 0.1 s jumps 2 m: from x = -1 straight over a sphere of radius 0.2 at 0.
    results = {}
    for detection in ('discrete', 'continuous'):
        p = calm(obstacle_centers=[[0, 0, 0]], obstacle_radii=[0.2], restitution=1.0,
                 collision_detection=detection)
        ps = one(p, (-1.0, 0, 0), (20.0, 0, 0), backend=backend)
        ps.step()
        results[detection] = (ps.x[0].copy(), ps.v[0].copy())
    x, v = results['discrete']
    np.testing.assert_allclose(x, [1.0, 0, 0])  # tunnelled straight through
    np.testing.assert_allclose(v, [20.0, 0, 0])
    x, v = results['continuous']
    np.testing.assert_allclose(x, [-0.2 * (1 + 1e-6), 0, 0], rtol=1e-12)  # stopped at contact
    np.testing.assert_allclose(v, [-20.0, 0, 0])  # bounced, c = 1


def spawn_params(**kw):
    base = dict(emitter=(5.0, 6.0, 7.0), ejection_velocity=(1, 2, 3), ejection_spread=0.0,
                mass_mean=2.0, mass_spread=0.5, lifetime_min=50, lifetime_max=60,
                attractor=(100, 0, 0), k1=0.0, k2=0.0, far_distance=FAR)
    base.update(kw)
    return SimParams(**base)


def assert_respawned(ps, p):
    assert ps.respawned[0] and ps.respawn_count == 1
    np.testing.assert_allclose(ps.segments[0], [p.emitter, p.emitter])  # zero-length segment
    np.testing.assert_allclose(ps.v[0], p.ejection_velocity)
    assert 1.5 <= ps.m[0] <= 2.5
    assert 50 <= ps.life[0] <= 60 and ps.age[0] == 0


@pytest.mark.parametrize('backend', BACKENDS)
def test_respawn_when_lifetime_runs_out(backend):
    p = spawn_params()
    ps = one(p, (0, 0, 0), (0, 0, 0), backend=backend, life=2)
    ps.step()
    assert not ps.respawned[0] and ps.life[0] == 1
    ps.step()
    assert_respawned(ps, p)


@pytest.mark.parametrize('backend', BACKENDS)
def test_respawn_when_far_from_scene_centre(backend):
    p = spawn_params(far_distance=10.0, scene_center=(1, 0, 0))
    ps = one(p, (10.9, 0, 0), (0, 0, 0), backend=backend)
    ps.step()
    assert not ps.respawned[0]
    ps.set_state(x=[[11.1, 0, 0]])
    ps.step()
    assert_respawned(ps, p)


@pytest.mark.parametrize('backend', BACKENDS)
def test_respawn_when_captured_by_attractor(backend):
    p = spawn_params(attractor=(0, 0, 1.0), capture_radius=0.1)
    ps = one(p, (0, 0, 0.85), (0, 0, 0), backend=backend)
    ps.step()
    assert not ps.respawned[0]
    ps.set_state(x=[[0, 0, 0.95]])
    ps.step()
    assert_respawned(ps, p)


def test_lifetimes_and_masses_stay_within_bounds():
    p = spawn_params(lifetime_min=20, lifetime_max=30, mass_mean=1.0, mass_spread=1.5)
    ps = ParticleSystem(3000, p, seed=2, backend='numpy')
    seen = set()
    for _ in range(70):
        ps.step()
        assert ((ps.life >= 0) & (ps.life <= 30)).all()
        assert (ps.m >= MIN_MASS_FRACTION * 1.0).all()
        seen.update(np.unique(ps.life[ps.respawned]).tolist())
    assert seen == set(range(20, 31))  # the whole inclusive range occurs, nothing else


def test_initial_state_fills_the_scene():
    p = SimParams()
    ps = ParticleSystem(5000, p, seed=3, backend='numpy')
    spread = ps.x.std(axis=0)
    assert (spread > 0.3).all()  # not all at the emitter
    assert len(np.unique(ps.life)) > 100  # staggered lifetimes, so respawns do not pulse
    assert (ps.age >= 0).all() and (ps.age + ps.life <= p.lifetime_max).all()


@pytest.mark.parametrize('backend', BACKENDS)
def test_runs_are_deterministic(backend):
    p = SimParams(obstacle_centers=[[0, 0, 1]], obstacle_radii=[0.5])
    a = ParticleSystem(2000, p, seed=9, backend=backend)
    b = ParticleSystem(2000, p, seed=9, backend=backend)
    for _ in range(100):
        a.step()
        b.step()
    assert np.array_equal(a.segments, b.segments) and np.array_equal(a.v, b.v)
    assert np.array_equal(a.life, b.life)


@pytest.mark.skipif(not numba_available(), reason='numba is not installed')
@pytest.mark.parametrize('detection', ['discrete', 'continuous'])
def test_numba_agrees_with_numpy(detection):
    p = SimParams(obstacle_centers=[[-1.2, 0, 1.6], [0.8, 1, 1], [0.6, -1.1, 1.9]],
                  obstacle_radii=[0.55, 0.45, 0.4], collision_detection=detection,
                  lifetime_min=30, lifetime_max=90)
    a = ParticleSystem(3000, p, seed=5, backend='numpy')
    b = ParticleSystem(3000, p, seed=5, backend='numba')
    respawns = 0
    for _ in range(150):
        a.step()
        b.step()
        respawns += a.respawn_count
        assert np.array_equal(a.respawned, b.respawned)
    assert respawns > 3000  # the comparison covered many respawns
    np.testing.assert_allclose(a.segments, b.segments, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.v, b.v, rtol=1e-9, atol=1e-9)
    assert np.array_equal(a.life, b.life)


@pytest.mark.parametrize('backend', BACKENDS)
def test_segments_join_consecutive_positions(backend):
    ps = ParticleSystem(500, SimParams(lifetime_min=1000, lifetime_max=1000), seed=1,
                        backend=backend)
    before = ps.x.copy()
    ps.step()
    keep = ~ps.respawned
    np.testing.assert_array_equal(ps.segments[keep, 0], before[keep])
    np.testing.assert_array_equal(ps.segments[:, 1], ps.x)


@pytest.mark.parametrize('backend', BACKENDS)
def test_step_writes_segments_into_a_given_buffer(backend):
    p = SimParams(obstacle_centers=[[0, 0, 1]], obstacle_radii=[0.5], lifetime_min=5,
                  lifetime_max=20)
    a = ParticleSystem(1000, p, seed=3, backend=backend)
    b = ParticleSystem(1000, p, seed=3, backend=backend)
    bufs = [np.full((1000, 2, 3), np.nan), np.full((1000, 2, 3), np.nan)]
    for k in range(40):  # alternating buffers, as the simulator's two frames do
        a.step()
        out = bufs[k % 2]
        b.step(out=out)
        assert b.segments is out
        np.testing.assert_array_equal(out, a.segments)  # every element, respawns included
    np.testing.assert_array_equal(b.x, a.x)
    with pytest.raises(ValueError, match='shape'):
        b.step(out=np.zeros((999, 2, 3)))
    with pytest.raises(ValueError, match='float64'):
        b.step(out=np.zeros((1000, 2, 3), np.float32))


@pytest.mark.parametrize('backend', BACKENDS)
def test_resize_keeps_order_and_state(backend):
    ps = ParticleSystem(100, SimParams(), seed=1, backend=backend)
    ps.step()
    head = ps.segments[:60].copy()
    ps.resize(250)
    assert ps.count == 250 and ps.x.shape == (250, 3)
    np.testing.assert_array_equal(ps.segments[:60], head)
    ps.resize(60)
    np.testing.assert_array_equal(ps.segments, head)
    ps.step()
    assert np.isfinite(ps.segments).all()


def test_backend_switch_carries_state():
    if not numba_available():
        pytest.skip('numba is not installed')
    ps = ParticleSystem(200, SimParams(), seed=1, backend='numpy')
    ref = ParticleSystem(200, SimParams(), seed=1, backend='numpy')
    for _ in range(5):
        ps.step()
        ref.step()
    ps.set_backend('numba')
    ps.step()
    ref.step()
    np.testing.assert_allclose(ps.segments, ref.segments, rtol=1e-12)


def test_bad_params_are_refused():
    with pytest.raises(ValueError, match='radii'):
        SimParams(obstacle_centers=[[0, 0, 0]], obstacle_radii=[0.0])
    with pytest.raises(ValueError, match='centres'):
        SimParams(obstacle_centers=[[0, 0, 0]], obstacle_radii=[1.0, 2.0])
    with pytest.raises(ValueError, match='collision_mode'):
        SimParams(collision_mode='sticky')
    with pytest.raises(ValueError, match='backend'):
        ParticleSystem(1, backend='cuda')


@pytest.mark.skipif(not numba_available(), reason='numba is not installed')
def test_kernel_threads_leave_a_core_and_are_set_in_the_calling_thread_only():
    import threading

    import numba

    from particle_sim.core.backend import PARALLEL_FROM, kernel_threads, use_kernel_threads

    full = numba.config.NUMBA_NUM_THREADS
    assert kernel_threads(PARALLEL_FROM - 1, cores=64) == 1
    # big systems: every core but one, which the senders and readers get
    assert kernel_threads(PARALLEL_FROM, cores=2) == 1
    assert kernel_threads(PARALLEL_FROM, cores=1) == 1
    assert kernel_threads(PARALLEL_FROM, cores=8) == min(full, 7)
    big = kernel_threads(2 * PARALLEL_FROM)
    seen = {}

    def stepper():
        use_kernel_threads(1000)
        seen['small'] = numba.get_num_threads()
        use_kernel_threads(2 * PARALLEL_FROM)
        seen['big'] = numba.get_num_threads()

    t = threading.Thread(target=stepper)
    t.start()
    t.join()
    assert seen == {'small': 1, 'big': big}
    assert numba.get_num_threads() == full  # this thread keeps its own count

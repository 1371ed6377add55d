"""Headless pixel tests of the renderer (EGL surfaceless, llvmpipe); its pure helpers are in
test/unit/test_render_helpers.py."""

import math

import numpy as np
import pytest

from particle_sim.viewer.render import demo_scene as d
from particle_sim.viewer.render import geometry as g
from particle_sim.viewer.render.camera import OrbitCamera

W, H = 200, 150
BG = (0.1, 0.2, 0.3)
BG8 = np.array([26, 51, 76], np.uint8)  # what GL stores for BG in an 8-bit buffer


@pytest.fixture(scope='module')
def gl():
    from particle_sim.viewer.render.context import ContextError, HeadlessContext

    try:
        ctx = HeadlessContext()
    except ContextError as e:
        pytest.fail(f'no headless EGL context: {e}')
    from particle_sim.viewer.render import renderer

    yield renderer
    ctx.close()


@pytest.fixture
def r(gl):
    rend = gl.Renderer(W, H, gl.Options(background=BG, show_grid=False, blending=False))
    return rend


def camera_at(target=(0, 0, 1), distance=5.0):
    cam = OrbitCamera()
    cam.target = np.array(target, float)
    cam.distance = distance
    cam.azimuth, cam.elevation = math.radians(-90), 0.0  # from -y, x to the right, z up
    return cam


def draw(r, cam, segments=None, scene=(), constraints=()):
    r.set_segments(segments if segments is not None else g.Segments.empty())
    r.set_layer('scene', g.build_drawlist(list(scene)))
    r.set_layer('constraints', g.build_drawlist(list(constraints)))
    r.render(cam)
    return r.read_pixels()


def not_bg(img):
    return np.any(img != BG8, axis=2)


def test_background_value_is_what_we_compare_against(r):
    img = draw(r, camera_at())
    assert img.shape == (H, W, 3)
    assert (img == BG8).all(), np.unique(img.reshape(-1, 3), axis=0)


def test_empty_scene_is_only_background_even_with_blending(gl):
    rend = gl.Renderer(W, H, gl.Options(background=BG, show_grid=False, blending=True,
                                        mode='billboards'))
    img = draw(rend, camera_at())
    assert (img == BG8).all()
    # The grid is the one thing an empty scene shows when it is on.
    rend.options.show_grid = True
    assert not_bg(draw(rend, camera_at())).sum() > 100


def test_red_segment_is_red_where_it_projects_and_nowhere_else(r):
    a, b = (-1.0, 0.0, 1.2), (1.0, 0.0, 0.6)
    seg = g.Segments(np.array([a, b], np.float32), np.array([[1, 0, 0, 1]] * 2, np.float32))
    cam = camera_at()
    img = draw(r, cam, seg)
    lit = not_bg(img)
    red = (img[..., 0] > 200) & (img[..., 1] < 40) & (img[..., 2] < 40)
    assert (lit == red).all(), 'every drawn pixel is red'
    pa, pb = r.project(cam, [a, b])
    length = np.linalg.norm(pb - pa)
    assert red.sum() >= 0.9 * length, (red.sum(), length)
    ys, xs = np.nonzero(red)
    centres = np.column_stack([xs + 0.5, ys + 0.5])
    # Distance of each red pixel centre from the projected segment.
    t = np.clip((centres - pa) @ (pb - pa) / length ** 2, 0, 1)
    dist = np.linalg.norm(centres - (pa + t[:, None] * (pb - pa)), axis=1)
    assert dist.max() < 1.5
    # Both ends are covered: the pixels nearest the projected end points are red.
    for p in (pa + 0.02 * (pb - pa), pb - 0.02 * (pb - pa)):
        x, y = int(p[0]), int(p[1])
        assert red[y - 1:y + 2, x - 1:x + 2].any()


def test_billboards_are_round_sprites_of_the_requested_size(r):
    seg = g.Segments(np.array([[0, 0, 0.9], [0, 0, 1.0]], np.float32),
                     np.array([[0, 1, 0, 1]] * 2, np.float32))
    r.options.mode, r.options.point_size = 'billboards', 40.0
    cam = camera_at()
    img = draw(r, cam, seg)
    lit = not_bg(img)
    ys, xs = np.nonzero(lit)
    cx, cy = r.project(cam, [(0, 0, 1.0)])[0]
    radius = np.hypot(xs + 0.5 - cx, ys + 0.5 - cy)
    assert radius.max() <= 20.8, 'nothing outside the disc'
    assert abs(lit.sum() - math.pi * 20 ** 2) < 0.06 * math.pi * 20 ** 2, lit.sum()
    # A square sprite would fill the corners of its bounding box; a disc leaves them empty.
    for dx, dy in ((-1, -1), (1, -1), (-1, 1), (1, 1)):
        x, y = int(cx + dx * 17), int(cy + dy * 17)
        assert not lit[y, x]
    assert lit[int(cy), int(cx) + 18] and lit[int(cy) + 18, int(cx)]
    # With blending on, additive glow: brightest in the middle, fading to the rim.
    r.options.blending = True
    img = draw(r, cam, seg).astype(int)
    centre, edge = img[int(cy), int(cx), 1], img[int(cy), int(cx) + 17, 1]
    assert centre > edge + 60 > BG8[1] + 60


def test_constraints_toggle_changes_exactly_the_constraint_pixels(r):
    cam = camera_at(distance=6.0)
    seg = g.Segments(np.array([[-2, 0, 2.2], [2, 0, 2.2]], np.float32),
                     np.array([[1, 1, 1, 1]] * 2, np.float32))
    scene = [d.marker(g.SPHERE, 'obstacles', 0, position=(1.2, 0, 1), scale=(0.8,) * 3,
                      color=(0.4, 0.5, 0.6, 1))]
    curve = [d.marker(g.SPHERE_LIST, 'inputs', 0, scale=(0.3,) * 3,
                      points=[(-1.6, 0, 0.4), (-0.8, 0, 0.6)], color=(1, 0.8, 0.2, 1)),
             d.marker(g.LINE_STRIP, 'curve', 0, points=[(-1.6, 0, 0.4), (-1.2, 0, 0.8),
                                                         (-0.8, 0, 0.6)], color=(1, 0, 1, 1))]
    r.options.show_constraints = True
    on = draw(r, cam, seg, scene, curve)
    r.options.show_constraints = False
    off = draw(r, cam, seg, scene, curve)
    r.options.show_constraints = True
    alone = draw(r, cam, None, (), curve)
    changed = np.any(on != off, axis=2)
    constraint_pixels = not_bg(alone)
    assert constraint_pixels.sum() > 100
    assert (changed == constraint_pixels).all()
    assert not_bg(off).sum() > 200, 'the rest of the scene is still drawn'


def test_obstacle_sphere_is_shaded_darker_at_its_rim(r):
    cam = camera_at(target=(0, 0, 1), distance=4.0)
    sphere = d.marker(g.SPHERE, 'obstacles', 0, position=(0, 0, 1), scale=(1.2,) * 3,
                      color=(0.5, 0.6, 0.8, 1))
    img = draw(r, cam, None, [sphere]).astype(float)
    lum = img @ np.array([0.3, 0.59, 0.11])
    cx, cy = r.project(cam, [(0, 0, 1)])[0]
    edge = r.project(cam, [(0.6, 0, 1)])[0][0] - cx  # silhouette radius [px]
    lit = not_bg(img.astype(np.uint8))
    assert abs(lit.sum() - math.pi * edge ** 2) < 0.08 * math.pi * edge ** 2
    centre = lum[int(cy) - 2:int(cy) + 3, int(cx) - 2:int(cx) + 3].mean()
    for dx, dy in ((-1, 0), (1, 0), (0, 1), (0, -1)):
        x, y = int(cx + dx * 0.93 * edge), int(cy + dy * 0.93 * edge)
        rim = lum[y, x]
        assert rim < 0.7 * centre, (dx, dy, rim, centre)
        assert lit[y, x] and rim > 0.25 * centre, 'the rim is still the lit sphere'


def test_window_blit_target_matches_fbo_read(gl, r):
    # Blitting into a second FBO (what the window does with framebuffer 0) copies pixels 1:1.
    from OpenGL import GL

    img = draw(r, camera_at(), g.segments_from_markers(d.segment_markers(500)), d.scene_markers())
    fbo, rb = GL.glGenFramebuffers(1), GL.glGenRenderbuffers(1)
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
    GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA8, W, H)
    GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
    GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0,
                                 GL.GL_RENDERBUFFER, rb)
    r.blit(W, H, target=fbo)
    GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, fbo)
    data = GL.glReadPixels(0, 0, W, H, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
    copy = np.frombuffer(data, np.uint8).reshape(H, W, 3)[::-1]
    assert (copy == img).all()
    GL.glDeleteFramebuffers(1, [fbo])
    GL.glDeleteRenderbuffers(1, [rb])


def test_png_rows_are_top_first(r, tmp_path):
    from PIL import Image

    from particle_sim.viewer.render.png import save_png

    # A sphere high in the view: the top half of the PNG has it, the bottom half does not.
    cam = camera_at(target=(0, 0, 1))
    high = d.marker(g.SPHERE, 'o', 0, position=(0, 0, 1.9), scale=(0.5,) * 3)
    path = save_png(str(tmp_path / 'a.png'), draw(r, cam, None, [high]))
    png = np.asarray(Image.open(path))
    assert not_bg(png[:H // 2]).sum() > 50 and not_bg(png[H // 2:]).sum() == 0


# --- pure helpers -------------------------------------------------------------------------------

def test_cached_scene_follows_markers_camera_and_options(r):
    """The static layers are drawn once and reused: every change must still show at once,
    and the particles keep being drawn over (and hidden behind) the cached scene."""
    cam = camera_at(target=(0, 0, 1), distance=4.0)
    sphere = d.marker(g.SPHERE, 'obstacles', 0, position=(0, 0, 1), scale=(1.0,) * 3,
                      color=(0.5, 0.6, 0.8, 1))
    first = draw(r, cam, None, [sphere])
    assert not_bg(first).sum() > 1000
    r.render(cam)
    assert np.array_equal(r.read_pixels(), first)  # reused, same pixels
    moved = d.marker(g.SPHERE, 'obstacles', 0, position=(0.8, 0, 1), scale=(1.0,) * 3,
                     color=(0.5, 0.6, 0.8, 1))
    r.set_layer('scene', g.build_drawlist([moved]))
    r.render(cam)
    img = r.read_pixels()
    cx = r.project(cam, [(0.8, 0, 1)])[0][0]
    assert abs(np.nonzero(not_bg(img))[1].mean() - cx) < 2  # the sphere moved
    cam.distance = 8.0
    r.render(cam)
    assert not_bg(r.read_pixels()).sum() < 0.5 * not_bg(img).sum()  # the camera moved
    # A segment behind the cached sphere is hidden by its depth; one beside it is drawn.
    seg = np.array([[[0.8, 2.0, 0.8], [0.8, 2.0, 1.2]], [[-1.2, 0, 0.8], [-1.2, 0, 1.2]]])
    r.set_segments(g.Segments(seg.reshape(-1, 3), np.tile([1, 0, 0, 1], (4, 1)).astype(
        np.float32)))
    r.render(cam)
    red = np.all(r.read_pixels() == (255, 0, 0), axis=2)
    (bx, _), (sx, _) = r.project(cam, [(0.8, 0, 1), (-1.2, 0, 1)])
    assert red[:, int(sx)].any() and not red[:, int(bx)].any()


# --- the same state from either particle topic --------------------------------------------------

def _both_topics(n=4000, steps=60, mode='speed', seed=5):
    """The simulator's two frames of one state (through the node's own fill code), taken by a
    viewer Feed as the bytes arrive: (segments from particles/segments, from particles/cloud,
    the raw segments)."""
    from particle_sim.core import colors
    from particle_sim.core.sim_params import SimParams
    from particle_sim.core.system import ParticleSystem
    from particle_sim.simulation.outputs import CloudOutput, SegmentsOutput
    from particle_sim.viewer.feed import Feed
    from particle_sim.wire.cloud import CloudFrame
    from particle_sim.wire.segment_frame import SegmentFrame

    ps = ParticleSystem(n, SimParams(obstacle_centers=[[-1.2, 0, 1.6]], obstacle_radii=[0.55],
                                     k1=30.0, k2=0.6), seed=seed, backend='numpy')
    for _ in range(steps):
        ps.step()
    rows = colors.color_rows(mode, age=ps.age, life=ps.life, v=ps.v, m=ps.m, speed_scale=8.0)
    sf, cf = SegmentFrame(n), CloudFrame(n)
    sf.points[:] = ps.segments
    SegmentsOutput(None, lambda: 1).fill(sf, ps, rows, (3, 4))
    CloudOutput(None, lambda: 1).fill(cf, ps, rows, (3, 4))
    feed = Feed(['particles/segments', 'particles/cloud'], warn=pytest.fail)
    feed.on_segments('particles/segments', sf.buffer.tobytes())
    a, _, _ = feed.take(-1)
    feed = Feed(['particles/cloud'], warn=pytest.fail)
    feed.on_cloud('particles/cloud', cf.buffer.tobytes())
    b, _, _ = feed.take(-1)
    return a, b, ps.segments.copy()


@pytest.mark.parametrize('mode, blending', [('lines', True), ('lines', False),
                                            ('billboards', True)])
def test_the_same_state_draws_the_same_pixels_from_either_topic(gl, mode, blending, tmp_path):
    from particle_sim.viewer.render.png import save_png

    seg_view, cloud_view, raw = _both_topics()
    rend = gl.Renderer(640, 360, gl.Options(background=BG, show_grid=False, blending=blending,
                                            mode=mode, point_size=4.0))
    cam = camera_at(target=(-0.5, 0, 1.4), distance=6.0)
    imgs = []
    for seg in (seg_view, cloud_view):
        rend.set_segments(seg)
        rend.render(cam)
        imgs.append(rend.read_pixels())
    save_png(str(tmp_path / f'segments_{mode}.png'), imgs[0])
    save_png(str(tmp_path / f'cloud_{mode}.png'), imgs[1])
    lit = not_bg(imgs[0]).sum()
    assert lit > 5000, f'only {lit} lit pixels: the test scene shows too little'
    assert np.array_equal(imgs[0], imgs[1]), \
        f'{np.any(imgs[0] != imgs[1], axis=2).sum()} pixels differ'
    # Not one empty picture twice: the exact segments, drawn unquantized, are close to it.
    exact = g.Segments(raw.reshape(-1, 3).astype(np.float32), seg_view.colors)
    rend.set_segments(exact)
    rend.render(cam)
    close = rend.read_pixels()
    diff = np.abs(close.astype(int) - imgs[0]).max(axis=2)
    print(f'{mode}: {lit} lit pixels; the unquantized segments change {(diff > 0).sum()} by '
          f'1, {(diff > 1).sum()} by more, {(diff > 8).sum()} by more than 8 levels')
    assert (diff > 8).sum() < 0.05 * lit  # short segments appear or vanish at a pixel

"""The viewer as a real window under Xvfb: it draws frames with its panel and saves PNGs."""

import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

if shutil.which('Xvfb') is None:
    pytest.skip('Xvfb is not installed (apt-get install xvfb): no display for the window test',
                allow_module_level=True)

from PIL import Image  # noqa: E402

from conftest import wait_for  # noqa: E402


@pytest.fixture(scope='module')
def display():
    """A private Xvfb server (depth 24) on a display number it picks itself."""
    read, write = os.pipe()
    proc = subprocess.Popen(['Xvfb', '-displayfd', str(write), '-screen', '0', '1280x800x24',
                             '-nolisten', 'tcp'], pass_fds=(write,), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    if not number:
        proc.kill()
        pytest.fail('Xvfb did not report a display number')
    yield f':{number}'
    proc.terminate()
    proc.wait(10)


RENDER_ONE = textwrap.dedent('''
    import sys, numpy as np
    from particle_sim.viewer.render import demo_scene as d, geometry as g
    window = sys.argv[1] == 'window'
    from particle_sim.viewer.render.context import HeadlessContext, WindowContext
    ctx = WindowContext(320, 200) if window else HeadlessContext()
    from particle_sim.viewer.render.renderer import Renderer
    from particle_sim.viewer.render.camera import OrbitCamera
    from particle_sim.viewer.app import _read_back_buffer
    r = Renderer(320, 200)
    r.set_segments(g.segments_from_markers(d.segment_markers(3000)))
    r.set_layer('scene', g.build_drawlist(d.scene_markers()[1:]))
    r.set_layer('constraints', g.build_drawlist(d.curve_markers()[1:]))
    r.render(OrbitCamera())
    if window:
        w, h = ctx.framebuffer_size()
        assert (w, h) == (320, 200), (w, h)
        r.blit(w, h)
        img = _read_back_buffer(w, h)
    else:
        img = r.read_pixels()
    np.save(sys.argv[2], img)
''')


def test_window_and_headless_give_identical_pixels(display, tmp_path):
    out = {}
    for kind in ('window', 'headless'):
        env = dict(os.environ, DISPLAY=display)
        if kind == 'headless':
            env.pop('DISPLAY')
        else:  # as a fresh shell would have it (the EGL tests here set these in-process)
            env.pop('PYOPENGL_PLATFORM', None)
            env.pop('EGL_PLATFORM', None)
        path = str(tmp_path / f'{kind}.npy')
        res = subprocess.run([sys.executable, '-c', RENDER_ONE, kind, path], env=env,
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, res.stderr[-2000:]
        out[kind] = np.load(path)
    assert out['window'].shape == (200, 320, 3)
    assert (out['window'] != out['window'][0, 0]).any(axis=2).sum() > 1000, 'a real scene'
    assert (out['window'] == out['headless']).all()


def test_window_with_panel_draws_frames_and_saves_screenshots(ros, display, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    from particle_sim.wire.markers import encode_segments

    out = tmp_path / 'png'
    env = ros.env(DISPLAY=display)
    ns = f'/window_test_{os.getpid()}'  # our own names, whatever else shares the domain
    viewer = ros.start('viewer', '--ros-args', '-r', f'__ns:={ns}', '-p', 'record_window:=true',
                       '-p', 'frame_interval:=0.4', '-p', f'output_dir:={out}',
                       '-p', 'width:=800', '-p', 'height:=500', '-p', 'duration:=30.0',
                       '-p', 'segment_topics:=[particles/segments]', env=env)
    pub = ros.node.create_publisher(MarkerArray, f'{ns}/particles/segments',
                                    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    ros.spin_until(lambda: pub.get_subscription_count() > 0 or viewer.poll() is not None, 30.0,
                   'the viewer to subscribe')
    assert viewer.poll() is None, ros.logs()
    # A fan of bright red segments around the default view's target.
    n = 400
    ang = np.linspace(0, 2 * np.pi, n)
    seg = np.zeros((n, 2, 3))
    seg[:, 0] = (0.0, 0.0, 1.2)
    seg[:, 1] = np.column_stack([1.5 * np.cos(ang), np.zeros(n), 1.2 + 1.5 * np.sin(ang)])
    colors = np.zeros((n, 2, 4), np.float32)
    colors[..., 0], colors[..., 3] = 1.0, 1.0

    def frames():
        pub.publish(encode_segments(seg, colors))
        return sorted(out.glob('window_*.png')) if out.exists() else []

    def red_in(img):
        scene = img[:, 330:]  # right of the panel
        return ((scene[..., 0] > 150) & (scene[..., 1] < 90) & (scene[..., 2] < 90)).sum()

    def latest():
        pngs = frames()
        if len(pngs) < 2:
            return None
        # The newest file may still be renamed into place; the one before is complete.
        return np.asarray(Image.open(pngs[-2]).convert('RGB')).astype(int)

    def drawn():
        im = latest()
        return (im,) if im is not None and red_in(im) > 500 else None

    (img,) = ros.spin_until(drawn, 40.0, 'a window PNG with the segments')
    assert img.shape == (500, 800, 3)
    # The panel: a title bar in imgui's blue at the top left, with light text inside.
    title = img[12:28, 20:300]
    assert ((title[..., 2] > title[..., 0] + 25) & (title[..., 2] > 60)).mean() > 0.5
    panel = img[40:300, 15:300]
    assert (panel.min(axis=2) > 170).sum() > 200, 'text in the panel'
    # The red fan projects around the view centre, and nowhere near the corners.
    assert red_in(img[:100]) == 0 and red_in(img[-60:]) == 0
    pngs = frames()
    # Frames keep coming: a later PNG exists, and the process is alive and well.
    wait_for(lambda: len(frames()) >= len(pngs) + 1, 20.0, what='a later frame')
    assert viewer.poll() is None, ros.logs()
    assert ros.stop(viewer) == 0, ros.logs()

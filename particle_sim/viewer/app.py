"""The viewer's animation loop: a GLFW window with a panel, or headless EGL writing PNGs.

No ROS imports. :meth:`ViewerApp.frame` runs one iteration and never waits for ROS: it takes
the newest decoded data from a :class:`~particle_sim.viewer.feed.Feed` (a reference swap),
draws into the renderer's FBO, and either blits it to the window (double buffered, then the
panel on top and a buffer swap) or saves it as a PNG every ``frame_interval`` seconds.

A PNG that cannot be written is reported once per folder at WARN (with the count of the ones
that followed, when writing works again), never once per frame; ``png_written`` and
``png_failed`` count them for ``/diagnostics`` and the exit status.
"""

import os
import time
from dataclasses import dataclass

from particle_sim.viewer.render.colors import parse_color
from particle_sim.wire.reports import Failures


@dataclass
class Settings:
    """Live view settings, written by the node's parameter callback, read every frame."""

    headless: bool = False
    width: int = 1280
    height: int = 720
    render_mode: str = 'lines'
    show_constraints: bool = True
    blending: bool = True
    point_size: float = 5.0
    background: str = '#0b0f17'
    show_grid: bool = True
    output_dir: str = 'out/viewer'
    frame_interval: float = 1.0
    duration: float = 0.0
    max_fps: float = 60.0
    record_window: bool = False
    show_panel: bool = True


class ViewerApp:
    """Owns the GL context, renderer, camera and (in a window) the panel.

    ``controls`` is a :class:`~particle_sim.viewer.controls.Controls` or None; ``set_param``
    (name, value) changes one of the viewer's own parameters, so keys and the panel go through
    the same validation as ``ros2 param set``.
    """

    def __init__(self, settings, feed, controls=None, set_param=None, log=print,
                 clock=time.monotonic, warn=None):
        self.s, self.feed, self.controls = settings, feed, controls
        self.log, self.clock = log, clock
        self.writes = Failures(warn or log, log)
        self.set_param = set_param or (lambda name, value: setattr(self.s, name, value))
        from particle_sim.viewer.render.context import HeadlessContext, WindowContext

        if settings.headless:
            self.ctx = HeadlessContext()
            self.window = None
        else:
            self.ctx = WindowContext(settings.width, settings.height)
            self.window = self.ctx.window
        from particle_sim.viewer.render.camera import OrbitCamera
        from particle_sim.viewer.render.renderer import Options, Renderer

        self.options = Options()
        self.renderer = Renderer(settings.width, settings.height, self.options)
        self.camera = OrbitCamera()
        self.version = -1
        self.started = clock()
        self.next_png = self.started + settings.frame_interval
        self._interval = settings.frame_interval
        self._last_png = self.started
        self.png_count = 0
        self.png_written = 0
        self.png_failed = 0
        self.frames_drawn = 0
        self.done = False
        self.stale = 0.0
        self.fps = 0.0
        self.draw_ms = 0.0
        self._last_frame = None
        self._framed_once = False
        self.screenshot_request = False
        self.panel = None
        if self.window is not None:
            from particle_sim.viewer.panel import Panel

            self.panel = Panel(self)
        self.log(f'viewer: {"headless EGL" if settings.headless else "window"} '
                 f'{settings.width}x{settings.height}, OpenGL '
                 f'{self._gl_string()}')

    @staticmethod
    def _gl_string():
        from OpenGL import GL

        return (GL.glGetString(GL.GL_VERSION) or b'?').decode() + ' / ' + \
            (GL.glGetString(GL.GL_RENDERER) or b'?').decode()

    # --- one frame --------------------------------------------------------------------------
    def apply_settings(self):
        o, s = self.options, self.s
        o.mode, o.blending, o.point_size = s.render_mode, s.blending, s.point_size
        o.show_constraints, o.show_grid = s.show_constraints, s.show_grid
        try:
            o.background = parse_color(s.background)
        except ValueError:
            pass  # the parameter callback already rejected it; keep the old colour

    def update_scene(self):
        """Upload whatever the feed has that is newer than what is drawn."""
        seg, self.version, layers = self.feed.take(self.version)
        if seg is not None:
            self.renderer.set_segments(seg)
        for name, dl in layers.items():
            self.renderer.set_layer(name, dl)
        if not self._framed_once and self.renderer.layers['scene'].drawlist.bounds() is not None:
            self._framed_once = True
            self.frame_scene()
        self.stale = self.feed.stale_for()

    def draw_scene(self):
        """Take new data and draw the scene into the FBO (the work of every frame)."""
        self.apply_settings()
        self.update_scene()
        self.renderer.render(self.camera)

    def frame(self):
        """One iteration of the loop; sets :attr:`done` when the viewer should quit."""
        now = self.clock()
        if self.s.frame_interval != self._interval:
            # A new interval counts from the last PNG, not from the old schedule.
            self._interval = self.s.frame_interval
            self.next_png = min(self.next_png, self._last_png + self._interval)
        if self.s.duration > 0 and now - self.started >= self.s.duration:
            self.done = True
            return
        if self.window is None:
            self._headless_frame(now)
        else:
            self._window_frame(now)

    def _headless_frame(self, now):
        if now < self.next_png:
            time.sleep(min(0.05, self.next_png - now))
            return
        self.next_png = max(self.next_png + self.s.frame_interval, now + 1e-3)
        self._last_png = now
        t0 = self.clock()
        self.renderer.resize(self.s.width, self.s.height)
        self.draw_scene()
        self.draw_ms = (self.clock() - t0) * 1000.0
        img = self.renderer.read_pixels()
        if self.stale:
            img = _stamp_no_data(img, self.stale)
        self._save(img, 'frame')

    def _window_frame(self, now):
        import glfw

        glfw.poll_events()
        if self.ctx.should_close():
            self.done = True
            return
        t0 = self.clock()
        fw, fh = self.ctx.framebuffer_size()
        if fw == 0 or fh == 0:  # minimised
            time.sleep(0.05)
            return
        self.renderer.resize(fw, fh)
        self.draw_scene()
        self.renderer.blit(fw, fh)
        if self.panel is not None:
            self.panel.draw(fw, fh, self.s.show_panel)
        self.draw_ms = 0.9 * self.draw_ms + 0.1 * (self.clock() - t0) * 1000.0
        self.frames_drawn += 1
        # imgui lays auto-sized windows out on their first frame and shows them from the next
        record = self.s.record_window and now >= self.next_png and self.frames_drawn > 2
        if self.screenshot_request or record:
            if record:
                self.next_png = max(self.next_png + self.s.frame_interval, now + 1e-3)
                self._last_png = now
            self._save(_read_back_buffer(fw, fh),
                       'screenshot' if self.screenshot_request else 'window')
            self.screenshot_request = False
        self.ctx.swap()
        self._pace(now)

    def _pace(self, started):
        if self._last_frame is not None:
            dt = started - self._last_frame
            if dt > 0:
                self.fps = 1.0 / dt if self.fps == 0 else 0.9 * self.fps + 0.1 / dt
        self._last_frame = started
        while self.s.max_fps > 0:  # re-read each slice: a new cap cuts the wait short
            rest = 1.0 / self.s.max_fps - (self.clock() - started)
            if rest <= 0:
                break
            time.sleep(min(rest, 0.05))

    def _save(self, img, prefix):
        from particle_sim.viewer.render.png import save_png

        self.png_count += 1
        folder = self.s.output_dir
        path = os.path.join(folder, f'{prefix}_{self.png_count:06d}.png')
        kind = f'writing PNGs to {folder}'
        try:
            save_png(path, img)
        except (OSError, ValueError) as e:
            self.png_failed += 1
            self.writes.failed(kind, f'{path}: {e.strerror if isinstance(e, OSError) else e}')
            return None
        self.png_written += 1
        self.writes.ok(kind)
        if prefix == 'screenshot':
            self.log(f'viewer: saved {path}')
        return path

    # --- actions (keys and panel) -----------------------------------------------------------
    def frame_scene(self):
        b = self.renderer.bounds()
        if b is not None:
            self.camera.frame(*b, aspect=self.renderer.width / self.renderer.height)

    def toggle_mode(self):
        self.set_param('render_mode', 'billboards' if self.s.render_mode == 'lines' else 'lines')

    def toggle_constraints(self):
        self.set_param('show_constraints', not self.s.show_constraints)

    def toggle_pause(self):
        if self.controls is not None:
            self.controls.toggle_pause()

    def close(self):
        if self.panel is not None:
            self.panel.close()
        self.ctx.close()


def _read_back_buffer(width, height):
    """The window's back buffer (scene plus panel) as uint8 (height, width, 3), top row first."""
    import numpy as np
    from OpenGL import GL

    GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, 0)
    GL.glReadBuffer(GL.GL_BACK)
    GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
    data = GL.glReadPixels(0, 0, width, height, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
    return np.frombuffer(data, np.uint8).reshape(height, width, 3)[::-1].copy()


def _stamp_no_data(img, seconds):
    """Headless frames say when they show old data: a caption in the top-left corner."""
    from PIL import Image, ImageDraw

    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    text = f'no data for {seconds:.0f} s'
    draw.rectangle((8, 8, 16 + 7 * len(text), 30), fill=(60, 20, 20))
    draw.text((12, 12), text, fill=(255, 150, 130))
    import numpy as np

    return np.asarray(im)

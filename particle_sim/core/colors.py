"""Per-particle colours: a value per particle through a colour ramp, tail dimmer than head.

No ROS imports. ``color_mode`` picks the value: ``age`` (share of the lifetime used), ``speed``
(|v| against ``speed_scale``), ``mass`` (against the new-particle mass range) or ``uniform``.
The value picks a row of a 256-entry ramp (:func:`color_rows`, computed once per step); the
segments take float RGBA pairs from it (:func:`colors_from_rows`), the cloud a packed
``0xFFRRGGBB`` per particle (:data:`PACKED_LUT`, :data:`PACKED_UNIFORM`).
"""

from typing import Any, NamedTuple, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

from particle_sim.core.quantize import paint_points

COLOR_MODES = ('age', 'speed', 'mass', 'uniform')

# Fire ramp from 0 (new, fast or light) to 1 (old, slow or heavy): white-yellow to deep red.
_RAMP_KEYS = np.array([
    [1.00, 1.00, 0.85],
    [1.00, 0.85, 0.25],
    [1.00, 0.45, 0.05],
    [0.80, 0.10, 0.05],
    [0.35, 0.05, 0.25],
], dtype=np.float32)
LUT_SIZE = 256
_LUT = np.stack([np.interp(np.linspace(0, 1, LUT_SIZE), np.linspace(0, 1, len(_RAMP_KEYS)),
                           _RAMP_KEYS[:, c]) for c in range(3)], axis=1).astype(np.float32)

UNIFORM_RGB = (0.35, 0.75, 1.0)
TAIL_RGB = 0.35  # tail brightness as a share of the head's, for the motion-blur look
TAIL_ALPHA = 0.15
HEAD_ALPHA = 1.0


def _pair(rgb: ArrayLike) -> np.ndarray:
    """(..., 2, 4) tail and head RGBA for head colours rgb (..., 3)."""
    rgb = np.asarray(rgb, np.float32)
    out = np.empty(rgb.shape[:-1] + (2, 4), np.float32)
    out[..., 1, :3] = rgb
    out[..., 1, 3] = HEAD_ALPHA
    out[..., 0, :3] = rgb * np.float32(TAIL_RGB)
    out[..., 0, 3] = TAIL_ALPHA
    return out


_LUT2 = _pair(_LUT)  # (LUT_SIZE, 2, 4): one gather gives both ends of a segment
_UNIFORM2 = _pair(UNIFORM_RGB)


def to_8bit(rgb: ArrayLike) -> np.ndarray:
    """Colour channels in [0, 1] to 8-bit values (round to nearest), as uint32."""
    return np.clip(np.rint(np.asarray(rgb, np.float64) * 255.0), 0, 255).astype(np.uint32)


def pack_rgb(rgb: ArrayLike) -> np.ndarray:
    """Head colours (..., 3) in [0, 1] as uint32 ``0xFFRRGGBB`` (bytes B, G, R, 0xFF in
    little-endian memory: what RViz's RGB8 and Foxglove's packed colour modes read)."""
    c = to_8bit(rgb)
    return np.uint32(0xFF000000) | (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]


PACKED_LUT = pack_rgb(_LUT)  # (LUT_SIZE,) uint32: the ramp's rows, packed
PACKED_UNIFORM = int(pack_rgb(UNIFORM_RGB))


def lut_index(t: ArrayLike) -> np.ndarray:
    """LUT rows (N,) intp for values t (N,) in [0, 1] (clipped; NaN counts as 0)."""
    t = np.nan_to_num(np.asarray(t, dtype=np.float32), nan=0.0, posinf=1.0, neginf=0.0)
    np.clip(t, 0.0, 1.0, out=t)
    t *= LUT_SIZE - 1
    t += 0.5
    return t.astype(np.intp)


def ramp(t: ArrayLike) -> np.ndarray:
    """Head RGB (N, 3) float32 for values t (N,) in [0, 1]."""
    return _LUT[lut_index(t)]


def color_value(mode: str, age: Optional[ArrayLike] = None, life: Optional[ArrayLike] = None,
                v: Optional[ArrayLike] = None, m: Optional[ArrayLike] = None,
                speed_scale: float = 8.0,
                mass_range: Tuple[float, float] = (0.7, 1.3)) -> Optional[np.ndarray]:
    """The ramp input (N,) in [0, 1] for ``mode``; None for ``uniform``.

    ``age``/``life`` (N,) int steps since spawn / steps left; ``v`` (N, 3) [m/s]; ``m`` (N,)
    [kg]; ``speed_scale`` [m/s] maps to 1; ``mass_range`` (lo, hi) [kg] maps to 0..1.
    """
    if mode == 'age':
        age = np.asarray(age, dtype=np.float32)
        total = age + np.asarray(life, dtype=np.float32)
        return age / np.maximum(total, 1.0)
    if mode == 'speed':
        v = np.asarray(v, dtype=np.float32)
        return np.sqrt(np.einsum('ij,ij->i', v, v)) / np.float32(speed_scale)
    if mode == 'mass':
        lo, hi = mass_range
        return (np.asarray(m, dtype=np.float32) - lo) / max(hi - lo, 1e-9)
    if mode == 'uniform':
        return None
    raise ValueError(f"unknown color_mode '{mode}'; use one of {', '.join(COLOR_MODES)}")


def color_rows(mode: str, out: Optional[np.ndarray] = None, use_numba: bool = False,
               **values: Any) -> Optional[np.ndarray]:
    """Ramp rows (N,) intp for ``mode`` (``values`` as for :func:`color_value`); None for
    ``uniform``. ``use_numba`` takes the one-pass kernel where numba is installed (the same
    rows), writing into ``out`` (N,) intp when its size fits."""
    kernel = _rows_kernel() if use_numba and mode in _KERNEL_MODES else None
    if kernel is None:
        t = color_value(mode, **values)
        return None if t is None else lut_index(t)
    age, life, v, m = (values.get(k) for k in ('age', 'life', 'v', 'm'))
    given = next(a for a in (age, v, m) if a is not None)
    n = len(given)
    if out is None or out.shape != (n,) or out.dtype != np.intp:
        out = np.empty(n, np.intp)
    none = np.zeros(0)
    kernel(_KERNEL_MODES[mode], none if age is None else np.asarray(age),
           none if life is None else np.asarray(life),
           np.zeros((0, 3)) if v is None else np.asarray(v), none if m is None else np.asarray(m),
           *_ramp(values.get('speed_scale', 8.0), values.get('mass_range', (0.7, 1.3))), out)
    return out


def _ramp(speed_scale: float,
          mass_range: Tuple[float, float]) -> Tuple[np.float32, np.float32, np.float32,
                                                    np.float32]:
    """(speed scale, mass low, mass span, top row), float32, as the numba kernels take them."""
    lo, hi = mass_range
    return (np.float32(speed_scale), np.float32(lo), np.float32(max(hi - lo, 1e-9)),
            np.float32(LUT_SIZE - 1))


class Paint(NamedTuple):
    """The packed colours a compact step writes (``ParticleSystem.step(paint=...)``):
    ``rgb`` (N,) uint32, any stride (a cloud frame's field), for ``mode`` (COLOR_MODES)."""

    rgb: np.ndarray
    mode: str
    speed_scale: float = 8.0  # [m/s] speed at the top of the ramp
    mass_range: Tuple[float, float] = (0.7, 1.3)  # [kg] masses mapped onto the ramp

    def packed(self, age: np.ndarray, life: np.ndarray, v: np.ndarray,
               m: np.ndarray) -> np.ndarray:
        """The packed colours (K,) uint32 of K particles (the numpy reference)."""
        rows = color_rows(self.mode, age=age, life=life, v=v, m=m,
                          speed_scale=self.speed_scale, mass_range=self.mass_range)
        out = np.empty(len(m), np.uint32)
        paint_points(out, rows, PACKED_LUT, PACKED_UNIFORM, use_numba=False)
        return out

    def kernel_args(self, born: np.ndarray, steps: int) -> Tuple[Any, ...]:
        """The physics kernel's paint arguments (core/kernel_numba.py) for particles born at
        ``born`` (N,) and the step count ``steps`` after the step."""
        if self.mode not in COLOR_MODES:
            raise ValueError(f"unknown color_mode '{self.mode}'; use one of "
                             f"{', '.join(COLOR_MODES)}")
        mode = _KERNEL_MODES.get(self.mode, UNIFORM_MODE)
        return (self.rgb, mode, born, int(steps),
                *_ramp(self.speed_scale, self.mass_range), PACKED_LUT,
                np.uint32(PACKED_UNIFORM))


_KERNEL_MODES = {'age': 0, 'speed': 1, 'mass': 2}  # colors_numba.AGE, SPEED, MASS
UNIFORM_MODE = -1  # colors_numba.UNIFORM
_ROWS: Any = None


def _rows_kernel() -> Any:
    """The numba rows kernel, or None without numba (looked up once)."""
    global _ROWS
    if _ROWS is None:
        try:
            from particle_sim.core import colors_numba
        except ImportError:
            _ROWS = False
        else:
            _ROWS = colors_numba.rows
    return _ROWS or None


def colors_from_rows(rows: Optional[np.ndarray], n: int,
                     out: Optional[np.ndarray] = None) -> np.ndarray:
    """RGBA (N, 2, 4) float32 for ramp ``rows`` (None: the uniform colour): ``[:, 0]`` the dim
    tail, ``[:, 1]`` the head. ``out`` (N, 2, 4) float32 is reused if given."""
    if out is None or out.shape != (n, 2, 4):
        out = np.empty((n, 2, 4), np.float32)
    if rows is None:
        out[:] = _UNIFORM2
    else:
        np.take(_LUT2, rows, axis=0, out=out, mode='clip')  # clip: unbuffered
    return out


def segment_colors(mode: str, n: int, out: Optional[np.ndarray] = None,
                   **values: Any) -> np.ndarray:
    """RGBA (N, 2, 4) float32: ``[:, 0]`` the dim tail, ``[:, 1]`` the head.

    ``values`` are passed to :func:`color_value`. ``out`` (N, 2, 4) float32 is reused if given.
    """
    return colors_from_rows(color_rows(mode, **values), n, out)

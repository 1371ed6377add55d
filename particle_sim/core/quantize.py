"""Motion segments in the cloud's compact form: float32 heads and int16 displacements. No ROS.

For particle i with segment ``seg[i] = (start, end)`` [m] (float64):

- ``head[i] = float32(end)``;
- ``disp[i] = rint((head[i] - start) / QUANTUM)`` per axis, int16, with ``QUANTUM`` = 1 mm. The
  difference is taken in float64 from the float32 head that is sent, so the only error is the
  rounding: a decoder's ``start' = head - QUANTUM * disp`` is within ``QUANTUM / 2`` (0.5 mm)
  of ``start`` per axis, 0.87 mm in all (float32 evaluation adds at most a few micrometres at
  the scene's scale).
- A displacement beyond ``DISP_MAX`` quanta (32.767 m in one step) on some axis is scaled by
  ``DISP_MAX / max|d|`` so it fits, keeping its direction; such particles are counted.

:func:`encode_points` fills a cloud frame's views (and the packed colours) in one pass, with
the numba kernel where numba is installed, else in numpy (:func:`quantize`, the reference;
both give the same bytes). :func:`starts` is the decoder's side.
"""

from typing import Callable, Optional, Tuple

import numpy as np

QUANTUM = 1e-3  # [m] one displacement unit
INV_QUANTUM = 1000.0  # [1/m]; the encoder multiplies by this (exact in every backend)
DISP_MAX = 32767  # largest |displacement| per axis [quanta]


def quantize(seg: np.ndarray, head: Optional[np.ndarray] = None,
             disp: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray, int]:
    """(head (N, 3) float32, disp (N, 3) int16, number clamped) for segments (N, 2, 3).

    ``head`` and ``disp`` are written in place when given (any strides, e.g. views into a
    message). The numpy reference of :func:`encode_points`.
    """
    seg = np.asarray(seg, np.float64)
    n = seg.shape[0]
    h = seg[:, 1].astype(np.float32)
    d = (h.astype(np.float64) - seg[:, 0]) * INV_QUANTUM
    np.rint(d, out=d)
    big = np.abs(d).max(axis=1, initial=0.0) > DISP_MAX
    clamped = int(np.count_nonzero(big))
    if clamped:
        rows = d[big]
        scale = DISP_MAX / np.abs(rows).max(axis=1)
        d[big] = np.rint(rows * scale[:, None])
    if head is None:
        head = np.empty((n, 3), np.float32)
    if disp is None:
        disp = np.empty((n, 3), np.int16)
    head[...] = h
    disp[...] = d.astype(np.int16)
    return head, disp, clamped


def starts(head: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """The segment starts (N, 3) float32 a decoder gets back: ``head - QUANTUM * disp``."""
    return (np.asarray(head, np.float32)
            - np.float32(QUANTUM) * np.asarray(disp).astype(np.float32))


_KERNELS: Optional[Tuple[Callable[..., int], Callable[..., None]]] = None
_LOOKED = False


def _numba_kernels() -> Optional[Tuple[Callable[..., int], Callable[..., None]]]:
    """(encode, paint) of core/quantize_numba.py, or None without numba (looked up once)."""
    global _KERNELS, _LOOKED
    if not _LOOKED:
        try:
            from particle_sim.core.quantize_numba import encode, paint
        except ImportError:
            _KERNELS = None
        else:
            _KERNELS = (encode, paint)
        _LOOKED = True
    return _KERNELS


def encode_points(seg: np.ndarray, head: np.ndarray, disp: np.ndarray, rgb: np.ndarray,
                  rows: Optional[np.ndarray], lut: np.ndarray, uniform: int,
                  use_numba: bool = True) -> int:
    """Fill ``head`` (N, 3) float32, ``disp`` (N, 3) int16 and ``rgb`` (N,) uint32 (views of
    any strides) from ``seg`` (N, 2, 3) float64 and the colour ramp ``rows`` (N,) intp into
    ``lut`` (256,) uint32 (None: every particle gets ``uniform``). Returns how many
    displacements were scaled down to fit. ``use_numba`` picks the fused kernel if installed.
    """
    kernels = _numba_kernels() if use_numba else None
    if kernels is not None:
        return int(kernels[0](seg, head, disp, rgb, *_paint_args(rows, lut, uniform),
                              INV_QUANTUM, float(DISP_MAX)))
    _, _, clamped = quantize(seg, head, disp)
    paint_points(rgb, rows, lut, uniform, use_numba=False)
    return clamped


def paint_points(rgb: np.ndarray, rows: Optional[np.ndarray], lut: np.ndarray, uniform: int,
                 use_numba: bool = True) -> None:
    """Only the packed colours of :func:`encode_points`: ``rgb`` (N,) uint32 from ``rows``
    (N,) into ``lut`` (None: ``uniform``), for a cloud whose points a compact step wrote."""
    kernels = _numba_kernels() if use_numba else None
    if kernels is not None:
        kernels[1](rgb, *_paint_args(rows, lut, uniform))
    elif rows is None:
        rgb[...] = np.uint32(uniform)
    else:
        np.take(lut, rows, out=rgb, mode='clip')


def _paint_args(rows: Optional[np.ndarray], lut: np.ndarray,
                uniform: int) -> Tuple[np.ndarray, np.ndarray, np.uint32, bool]:
    return (rows if rows is not None else np.zeros(0, np.intp), lut, np.uint32(uniform),
            rows is not None)

"""Defocus of a fixed-focus lens: the thin-lens blur circle and its pillbox kernel.

A lens of focal length f at f-number N focused at distance s_f images a point at distance s
into a disc of diameter (thin lens, geometric optics; e.g. Hecht, *Optics*, depth of field;
Ray, *Applied Photographic Optics*, Ch. 6)

    c = f^2 / (N (s_f - f)) |s - s_f| / s                                             (P1)

on the sensor, uniformly lit (a pillbox). The landing spans 0.3-2 m: a 3.907 mm f/2 lens
focused at 1 m blurs a dot at 0.3 m into a disc of 3.0 px (6 um pixels) and one at 2 m into
0.64 px. Left out: diffraction (the Airy core's equivalent Gaussian, 0.42 lambda N = 0.55 um =
0.09 px at 650 nm and f/2, is far below the 0.5 px aberration blur the read-out adds),
aberrations' dependence on field and focus, and the pupil's vignetting of the disc off axis.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["blur_circle_px", "pillbox"]


def blur_circle_px(focal_length_mm: float, f_number: float, focus_m: float, depth_m: float,
                   pixel_pitch_um: float) -> float:
    """Diameter (P1) of the blur circle of a point at ``depth_m``, px."""
    f = focal_length_mm * 1e-3
    c = f * f / (f_number * (focus_m - f)) * abs(depth_m - focus_m) / depth_m
    return c / (pixel_pitch_um * 1e-6)


def pillbox(diameter_px: float, supersample: int = 8) -> np.ndarray | None:
    """(k, k) float32 kernel of a uniform disc of ``diameter_px``, area-sampled on the pixel grid
    (``supersample``^2 points a pixel), summing to 1; None below a tenth of a pixel."""
    if not diameter_px > 0.1:
        return None
    r = diameter_px / 2.0
    half = int(math.ceil(r + 0.5))
    n = 2 * half + 1
    s = supersample
    x = (np.arange(n * s) + 0.5) / s - n / 2.0
    inside = (x[None, :] ** 2 + x[:, None] ** 2) <= r * r
    k = inside.reshape(n, s, n, s).mean(axis=(1, 3))
    return (k / k.sum()).astype(np.float32)

"""Laser speckle on the dots: integrated, fully developed speckle, seeded, per frame.

Model (J. W. Goodman, *Speckle Phenomena in Optics*, Roberts & Co. 2007, Sec. 5.4 "integrated
speckle" and Sec. 3.6 on polarisation): a rough (optically) diffuse surface lit by the laser
gives a fully developed speckle pattern in the image, whose complex coherence factor is the
Fourier transform of the exit pupil: for a circular pupil at f-number N,
``|mu(r)|^2 = [2 J1(v) / v]^2`` with ``v = pi r / (lambda N)``. A pixel of side L integrates
M independent speckle "cells",

    1/M = (1/L^2) integral integral (1 - |dx|/L)(1 - |dy|/L) |mu(dx, dy)|^2 ddx ddy    (S1)

(over |dx|, |dy| < L), and a depolarising surface adds two independent patterns (one per
polarisation), so ``M_total = P M`` (P = 2 fully depolarised, 1 polarisation-preserving). The
pixel's intensity then follows a gamma density of order M_total with mean 1 (Goodman Eq. 5-40),
per-pixel contrast ``C = 1/sqrt(M_total)``. For 650 nm, f/2 and 6 um pixels: M = 21.3,
C = 0.216 (P = 1) and 0.153 (P = 2); the centroid of a dot of sigma 1 px then jitters by
about C/sqrt(8 pi) = 0.043 / 0.031 px rms (independent pixels).

Limits: neighbouring pixels are drawn independently (the speckle grain, ~2.44 lambda N =
3.2 um, is half a pixel, so their correlation is small but not zero); each frame draws a new
pattern (the hovering vehicle moves the dot over the surface by more than a grain between
frames); the surface is taken as rough on the wavelength's scale everywhere (fully developed).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.special import j1

__all__ = ["coherence_cells", "pixel_contrast", "speckle_pattern"]


@lru_cache(maxsize=64)
def coherence_cells(wavelength_nm: float, f_number: float, pixel_pitch_um: float,
                    samples: int = 401) -> float:
    """M of (S1): speckle cells integrated by one square pixel (one polarisation)."""
    L = pixel_pitch_um
    d = np.linspace(-L, L, samples)
    dx, dy = np.meshgrid(d, d)
    v = math.pi * np.hypot(dx, dy) / (wavelength_nm * 1e-3 * f_number)
    with np.errstate(invalid="ignore", divide="ignore"):
        jinc2 = np.where(v > 1e-12, (2.0 * j1(v) / v) ** 2, 1.0)
    kernel = (1.0 - np.abs(dx) / L) * (1.0 - np.abs(dy) / L)
    step = d[1] - d[0]
    inv_m = float(np.trapezoid(np.trapezoid(kernel * jinc2, dx=step, axis=1), dx=step)) / L**2
    return 1.0 / inv_m


def pixel_contrast(wavelength_nm: float, f_number: float, pixel_pitch_um: float,
                   polarisations: int = 2) -> float:
    """Per-pixel speckle contrast 1/sqrt(P M)."""
    return 1.0 / math.sqrt(polarisations * coherence_cells(wavelength_nm, f_number, pixel_pitch_um))


def speckle_pattern(shape: tuple[int, int], wavelength_nm: float, f_number: float,
                    pixel_pitch_um: float, rng: np.random.Generator,
                    polarisations: int = 2, where: np.ndarray | None = None) -> np.ndarray:
    """(H, W) float32 multiplicative speckle of mean 1: gamma of order P M per pixel.

    ``where`` (optional, boolean of ``shape``): the pixels that need a value, e.g. those the
    laser lights (the dots' crops, ~1 % of a frame); the others are 1 and cost no draw (a full
    frame of gamma deviates costs ~12 ms). The pixels' values are independent either way.
    """
    m = polarisations * coherence_cells(wavelength_nm, f_number, pixel_pitch_um)
    if where is None:
        return (rng.gamma(m, 1.0 / m, size=shape)).astype(np.float32)
    out = np.ones(shape, np.float32)
    out[where] = rng.gamma(m, 1.0 / m, size=int(np.count_nonzero(where)))
    return out

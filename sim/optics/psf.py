"""The lens's point-spread function on the laser dots: defocus and diffraction.

**Defocus.** A lens of focal length f at f-number N focused at distance s_f images a point at
distance s into a disc of diameter (thin lens, geometric optics; e.g. Hecht, *Optics*, depth of
field; Ray, *Applied Photographic Optics*, Ch. 6)

    c = f^2 / (N (s_f - f)) |s - s_f| / s                                             (P1)

on the sensor, uniformly lit (a pillbox). The landing spans 0.3-2 m: a 3.907 mm f/2 lens
focused at 1 m blurs a dot at 0.3 m into a disc of 3.0 px (6 um pixels) and one at 2 m into
0.64 px.

**Diffraction** (opt-in ``[optics] diffraction = true``). The incoherent PSF of an aberration-free
circular pupil at f-number N and wavelength lambda is the Airy pattern; its optical transfer
function is the pupil's autocorrelation (Goodman, *Introduction to Fourier Optics*, 3rd ed.,
Sec. 6.3.3, Eq. 6-32)

    H_d(nu) = (2/pi) [arccos(nu/nu_c) - (nu/nu_c) sqrt(1 - (nu/nu_c)^2)],  nu_c = 1/(lambda N)  (P2)

(0 beyond nu_c; nu radial spatial frequency in cycles/um at the sensor). The geometric disc of
(P1) has ``H_c(nu) = 2 J1(pi c nu) / (pi c nu)`` (P3), and diffraction + defocus is their
product ``H = H_d H_c`` (P4): the Airy pattern convolved with the disc, exact for the geometric
disc and the usual approximation to the defocused diffraction PSF (Hopkins' OTF), which it
approaches at both ends (in focus: the Airy pattern; far from focus: the disc). The radial PSF
and its encircled energy follow by Hankel transforms of (P4) (:func:`radial_psf`,
:func:`encircled_energy`), and a rendered dot's crop is multiplied by (P4) in the discrete
Fourier domain (:func:`apply_otf`): the crop is pixel-integrated already (the renderer's box
filter), so the PSF is applied as a band-limited convolution that does not add a second pixel
box. At 650 nm and f/2 the Airy first zero is at 1.22 lambda N = 1.59 um (0.26 px) but the
pattern's 1/r^3 tail keeps 0.6 % of the light beyond 8 px, and its MTF at the pixels' Nyquist
frequency is 0.86 (the equivalent Gaussian's, sigma 0.42 lambda N: 0.96).

Left out: aberrations (the read-out's Gaussian ``blur_sigma_px`` stands for them and for the
sensor's crosstalk: with ``diffraction`` on it should hold those alone), their dependence on
field and focus, the pupil's vignetting of the disc off axis, the laser's spectral width (one
line), and diffraction and defocus of the background texture (the ambient gets the Gaussian
only: measured by scripts/ambient_diffraction.py, the Airy PSF would change the sunlit
texture's pixel contrast by 0.1-1.3 % and its 99.9th percentile by 0.1-0.5 %; docs/sensor.md). The light the Airy tail carries beyond a dot's crop is dropped (1 - EE at the crop's
half-width, below 1 %).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.special import j0, j1, roots_legendre

__all__ = ["blur_circle_px", "pillbox", "diffraction_mtf", "disc_otf", "otf", "radial_psf",
           "encircled_energy", "apply_otf"]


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


def diffraction_mtf(nu: np.ndarray, wavelength_nm: float, f_number: float) -> np.ndarray:
    """(P2): MTF of the aberration-free circular f/N pupil at radial frequency ``nu`` cycles/um."""
    x = np.clip(np.abs(np.asarray(nu, dtype=float)) * wavelength_nm * 1e-3 * f_number, 0.0, 1.0)
    return (2.0 / math.pi) * (np.arccos(x) - x * np.sqrt(1.0 - x * x))


def disc_otf(nu: np.ndarray, diameter_um: float) -> np.ndarray:
    """(P3): OTF of a uniform disc of ``diameter_um`` at radial frequency ``nu`` cycles/um."""
    a = math.pi * diameter_um * np.abs(np.asarray(nu, dtype=float))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(a > 1e-9, 2.0 * j1(a) / np.where(a > 1e-9, a, 1.0), 1.0)


def otf(nu: np.ndarray, wavelength_nm: float, f_number: float, defocus_um: float = 0.0
        ) -> np.ndarray:
    """(P4): diffraction (P2) times the defocus disc (P3) of diameter ``defocus_um``."""
    h = diffraction_mtf(nu, wavelength_nm, f_number)
    return h * disc_otf(nu, defocus_um) if defocus_um > 0 else h


@lru_cache(maxsize=4)
def _legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-1, 1], computed once per ``n``. scipy's
    ``roots_legendre`` is O(n) at large n; numpy's ``leggauss`` solves an n x n eigenproblem
    (1.2 s against 43 s at n = 4000 on a loaded 2-core machine; same nodes to 2e-16)."""
    t, w = roots_legendre(n)
    t.setflags(write=False)
    w.setflags(write=False)
    return t, w


def _frequency_nodes(wavelength_nm: float, f_number: float, n: int = 4000):
    """Gauss-Legendre nodes and weights on [0, nu_c] (H of (P4) is zero beyond)."""
    nu_c = 1.0 / (wavelength_nm * 1e-3 * f_number)
    t, w = _legendre(n)
    return 0.5 * nu_c * (t + 1.0), 0.5 * nu_c * w


def radial_psf(r_um: np.ndarray, wavelength_nm: float, f_number: float, defocus_um: float = 0.0
               ) -> np.ndarray:
    """PSF of (P4) at radii ``r_um`` (m,), per um^2 (integrates to 1 over the plane):
    ``2 pi integral H(nu) J0(2 pi nu r) nu dnu``."""
    nu, w = _frequency_nodes(wavelength_nm, f_number)
    h = otf(nu, wavelength_nm, f_number, defocus_um) * nu * w
    r = np.asarray(r_um, dtype=float)
    return 2.0 * math.pi * (j0(2.0 * math.pi * np.multiply.outer(r, nu)) @ h)


def encircled_energy(r_um: np.ndarray, wavelength_nm: float, f_number: float,
                     defocus_um: float = 0.0) -> np.ndarray:
    """Fraction of the PSF of (P4) within radius ``r_um`` (m,):
    ``2 pi r integral H(nu) J1(2 pi nu r) dnu``."""
    nu, w = _frequency_nodes(wavelength_nm, f_number)
    h = otf(nu, wavelength_nm, f_number, defocus_um) * w
    r = np.asarray(r_um, dtype=float)
    return 2.0 * math.pi * r * (j1(2.0 * math.pi * np.multiply.outer(r, nu)) @ h)


def apply_otf(crop: np.ndarray, pitch_um: float, wavelength_nm: float, f_number: float,
              defocus_um: float = 0.0) -> np.ndarray:
    """The pixel-integrated image ``crop`` (h, w) convolved with the PSF of (P4), same shape.

    The crop is zero-padded to twice its size (no wrap-around), multiplied by (P4) at the DFT's
    frequencies (``pitch_um`` um per pixel) and cut back: the light the PSF spreads beyond the
    crop is dropped.
    """
    h, w = crop.shape
    H, W = 2 * h, 2 * w
    fy = np.fft.fftfreq(H)[:, None] / pitch_um
    fx = np.fft.rfftfreq(W)[None, :] / pitch_um
    t = otf(np.hypot(fx, fy), wavelength_nm, f_number, defocus_um)
    padded = np.zeros((H, W))
    padded[:h, :w] = crop
    out = np.fft.irfft2(np.fft.rfft2(padded) * t, s=(H, W))[:h, :w]
    return out.astype(crop.dtype, copy=False)

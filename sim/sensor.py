"""Radiometry and the camera: spectral band weights, lens, sensor noise, ADC and auto exposure.

Pure numpy. The chain, per pixel:

1. Spectral weighting (why the renderer works in "electron radiance"). A sensor pixel turns
   spectral irradiance E_lambda into electrons at the rate
   ``integral E_lambda A QE(lambda) T_f(lambda) lambda/(h c) dlambda``. Light transport is
   linear and reflectance is separable (``rho = a(x) s(lambda)``, :mod:`laserbench.sim.scene.textures`), so each
   light group g (sun, sky/room light, laser) can be rendered once with a scalar emitter
   strength ``X_g = integral S_g(lambda) w(lambda) dlambda`` and a scalar reflectance
   ``a(x) k_g`` with ``k_g = integral S_g s w / integral S_g w``, where
   ``w = QE T_f lambda / (h c)`` (electrons per joule). The laser is a line: ``w(650 nm)``
   and ``s(650 nm)``. The rendered value is the *electron radiance* L_e in e-/(s m^2 sr).
2. Camera equation (image irradiance of a distant Lambertian scene, e.g. Szeliski Eq. 2.98):
   ``E = pi L T cos^4(alpha) / (4 N^2)``; pixel electron rate ``= E A_pix``.
3. Optional Gaussian blur (point-spread function).
4. Exposure: ``e = Poisson((rate + dark) t)`` clipped at the full well, plus Gaussian read
   noise, times the conversion gain ``g = gain * DN_max / full_well`` (DN per electron), plus
   the black level, rounded and clipped to [0, DN_max].

Photon transfer: the variance of a flat field in DN is ``g * (mean - black) + (g sigma_r)^2 +
1/12`` (shot noise, read noise, quantisation), the line the tests check.
"""
from __future__ import annotations

import math
from functools import cached_property, lru_cache
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from laserbench.algorithms.geometry import distort, undistort
from laserbench.algorithms.io import Camera

from laserbench.sim.scene import spectra
from laserbench.sim.scene.description import LaserSpec, LightingSpec, OpticsSpec, SensorSpec
from laserbench.sim.optics.filter import BandPass
from laserbench.sim.poisson import fast_deviate, slow_deviate
from laserbench.sim.resample import apply_operator, footprint_operator
from laserbench.sim.xoshiro import next_word, seed_state
from laserbench.sim.ziggurat import FI, KI, WI, fast_normal, slow_normal
from laserbench.sim.scene.spectra import WAVELENGTHS_NM, integrate, photons_per_joule

__all__ = ["GroupWeights", "spectral_weight", "group_weights", "pixel_rays", "off_axis_cos",
           "camera_equation_factor", "discrete_gaussian", "blur", "conversion_gain", "expected_dn",
           "Exposure", "fixed_pattern", "expose", "AutoExposure", "Passes", "Readout", "ExposureSequence",
           "DISTORTION_SUPERSAMPLE", "FOOTPRINT_SUBSAMPLES", "distortion_jacobian_fd",
           "area_ratio", "RenderCamera", "render_camera_from_camera", "warm_up"]


# --------------------------------------------------------------------------- band weights
@dataclass(frozen=True)
class GroupWeights:
    """Per light group: emitter strength and per-material band-weighted reflectance.

    Attributes
    ----------
    sun_e : electron irradiance of the direct sun on a surface facing it, e-/(s m^2)
        (``integral E_perp,lambda w dlambda``).
    sky_e : electron radiance of the uniform diffuse light, e-/(s m^2 sr).
    laser_e_per_j : electrons per joule of laser light reaching the pixel, 1/J
        (``QE(lambda_L) T_f(lambda_L) lambda_L/(h c)``).
    k : material -> (k_sun, k_sky, k_laser), band-weighted reflectance of the spectral shape.
    """

    sun_e: float
    sky_e: float
    laser_e_per_j: float
    k: dict


def spectral_weight(sensor: SensorSpec, filt: BandPass,
                    wl: np.ndarray = WAVELENGTHS_NM) -> np.ndarray:
    """w(lambda) = QE T_f lambda/(h c): electrons per joule of light reaching the pixel, (n,)."""
    return spectra.quantum_efficiency(sensor.qe, wl) * filt.transmission(wl) * photons_per_joule(wl)


def group_weights(lighting: LightingSpec, laser: LaserSpec, sensor: SensorSpec, filt: BandPass,
                  materials: list[str]) -> GroupWeights:
    """Band weights of the sun, sky and laser groups for ``materials`` (see module docstring)."""
    wl = WAVELENGTHS_NM
    w = spectral_weight(sensor, filt, wl)
    e_sun = spectra.scale_to_lux(spectra.source_shape(lighting.sun_spectrum, wl), 1.0, wl)
    e_sky = spectra.scale_to_lux(spectra.source_shape(lighting.diffuse_spectrum, wl), 1.0, wl)
    sun_e = lighting.sun_lux * float(integrate(e_sun * w, wl))
    sky_e = lighting.diffuse_lux * float(integrate(e_sky * w, wl)) / math.pi  # L = E / pi
    lam = np.array([laser.wavelength_nm])
    laser_w = float(spectral_weight(sensor, filt, lam)[0])
    k = {}
    for m in materials:
        s = spectra.reflectance_shape(m, wl)
        k_sun = float(integrate(e_sun * s * w, wl) / integrate(e_sun * w, wl))
        k_sky = float(integrate(e_sky * s * w, wl) / integrate(e_sky * w, wl))
        k_las = float(spectra.reflectance_shape(m, lam)[0])
        k[m] = (k_sun, k_sky, k_las)
    return GroupWeights(sun_e, sky_e, laser_w, k)


# --------------------------------------------------------------------------- lens
def pixel_rays(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) undistorted normalised coordinates (x, y) of every pixel centre's chief ray
    (:func:`laserbench.algorithms.geometry.undistort`)."""
    u = np.arange(camera.width, dtype=float)[None, :]
    v = np.arange(camera.height, dtype=float)[:, None]
    xn, yn = np.broadcast_arrays((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy)
    return undistort(camera, xn, yn)


def off_axis_cos(camera: Camera) -> np.ndarray:
    """(H, W) cosine of the angle between each pixel's chief ray and the optical axis."""
    xn, yn = pixel_rays(camera)
    return 1.0 / np.sqrt(1.0 + xn**2 + yn**2)


def camera_equation_factor(camera: Camera, optics: OpticsSpec, sensor: SensorSpec) -> np.ndarray:
    """(H, W) factor turning scene (electron) radiance into the pixel's rate:
    pi T cos^4 A J/(4 N^2), with J the lens's area ratio (:func:`area_ratio`, 1 without
    distortion; it is physics, not vignetting, and stays when ``vignetting`` is off).

    Units: m^2 sr (radiance in e-/(s m^2 sr) times this gives e-/s).
    """
    base = math.pi * optics.transmission * sensor.pixel_area_m2 / (4.0 * optics.f_number**2)
    J = area_ratio(camera)
    if not optics.vignetting:
        return base * J
    return base * off_axis_cos(camera) ** 4 * J


#: Largest share of the discrete Gaussian's variance its truncation may drop (the test holds
#: the kernel's variance to sigma^2 within 1e-6).
BLUR_VARIANCE_TAIL = 1e-9


@lru_cache(maxsize=16)
def discrete_gaussian(sigma_px: float) -> np.ndarray:
    """(2R + 1,) float64 taps of Lindeberg's discrete Gaussian ``T(n, t) = e^-t I_n(t)``,
    ``t = sigma_px^2`` (T. Lindeberg, "Scale-space for discrete signals", IEEE PAMI 12(3), 1990,
    Eq. 19; ``I_n`` the modified Bessel function of the first kind).

    It is the Gaussian of the pixel lattice: its taps sum to 1 and its variance
    ``sum n^2 T(n, t)`` is exactly t, so two of them convolve into the one of t1 + t2 (a sampled
    Gaussian has neither: OpenCV's 5-tap kernel at sigma 0.5 px has variance 0.215 px^2). The
    kernel is cut at the smallest R whose tail holds under :data:`BLUR_VARIANCE_TAIL` of the
    variance, then renormalised to sum 1.
    """
    from scipy.special import ive

    t = float(sigma_px) ** 2
    n = np.arange(0, int(math.ceil(8.0 * sigma_px)) + 12)
    half = ive(n, t)  # e^-t I_n(t), n >= 0 (T is even in n)
    tail = np.cumsum((2.0 * n**2 * half)[::-1])[::-1]  # variance carried by |m| >= n
    r = int(np.argmax(tail < BLUR_VARIANCE_TAIL * t)) - 1
    k = np.concatenate([half[r:0:-1], half[:r + 1]])
    return k / k.sum()


def blur(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian point-spread function of std ``sigma_px``, (H, W), reflected borders.

    The model is a Gaussian of variance ``sigma_px^2`` on the pixel grid, applied as the
    separable discrete Gaussian (:func:`discrete_gaussian`) whose variance is exactly that (the
    renderer's pixel box adds its own 1/12 px^2 before it).
    """
    if sigma_px <= 0:
        return image
    k = discrete_gaussian(float(sigma_px))
    return cv2.sepFilter2D(image, -1, k, k, borderType=cv2.BORDER_REFLECT)


# --------------------------------------------------------------------------- sensor readout
def conversion_gain(sensor: SensorSpec, gain: float) -> float:
    """DN per electron at analog ``gain``: gain * DN_max / full_well."""
    return gain * sensor.dn_max / sensor.full_well_e


def expected_dn(rate_e_s: np.ndarray, exposure_s: float, gain: float, sensor: SensorSpec
                ) -> np.ndarray:
    """Noise-free DN (float) of an electron-rate image, with full-well and DN clipping."""
    e = np.minimum((rate_e_s + sensor.dark_current_e_s) * exposure_s, sensor.full_well_e)
    dn = sensor.black_level_dn + e * conversion_gain(sensor, gain)
    return np.clip(dn, 0.0, sensor.dn_max)


@dataclass(frozen=True, eq=False)
class Exposure:
    """One read-out frame.

    Attributes
    ----------
    dn : (H, W) uint8 (8 bits) or uint16 image.
    electrons : (H, W) float32 collected electrons after the full-well clip, before read noise.
    exposure_s, gain : the exposure time (s) and analog gain used.
    """

    dn: np.ndarray
    electrons: np.ndarray
    exposure_s: float
    gain: float


@lru_cache(maxsize=8)
def _fixed_pattern(seed: int, shape: tuple[int, int], prnu: float, dsnu: float, row: float,
                   col: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from laserbench.sim.seeds import FIXED_PATTERN, seed_sequence

    g = np.random.default_rng(seed_sequence(seed, FIXED_PATTERN))
    H, W = shape
    gain = 1.0 + prnu * g.standard_normal(shape)
    dark = dsnu * g.standard_normal(shape)
    offset = row * g.standard_normal((H, 1)) + col * g.standard_normal((1, W))
    for a in (gain, dark, offset):
        a.setflags(write=False)
    return gain, dark, offset


def fixed_pattern(sensor: SensorSpec, shape: tuple[int, int]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The sensor's fixed-pattern noise, the same in every frame (seeded by ``fpn_seed``), or
    None when it has none: per-pixel response ``1 + prnu N(0, 1)`` (H, W), dark-current offset
    ``dsnu_e_s N(0, 1)`` e-/s (H, W), and row + column offsets in e- (H, W) added at read-out."""
    s = sensor
    if not (s.prnu or s.dsnu_e_s or s.row_noise_e or s.column_noise_e):
        return None
    return _fixed_pattern(int(s.fpn_seed), tuple(shape), s.prnu, s.dsnu_e_s, s.row_noise_e,
                          s.column_noise_e)


def expose(rate_e_s: np.ndarray, exposure_s: float, gain: float, sensor: SensorSpec,
           rng: np.random.Generator) -> Exposure:
    """Read out one exposure of the electron-rate image ``rate_e_s`` (H, W) in e-/s.

    Shot noise is Poisson in the collected electrons (signal and dark current), read noise is
    Gaussian of ``sensor.read_noise_e`` electrons, the charge saturates at the full well and
    the DN at ``2**bits - 1``; the fixed pattern (:func:`fixed_pattern`) scales the signal,
    offsets the dark current and adds row and column offsets.

    The draws: four raw words of ``rng``'s bit generator seed a xoshiro256** stream
    (:mod:`laserbench.sim.xoshiro`) that gives three 64-bit words per pixel (the normal and
    uniform of the pixel's Poisson deviate, :mod:`laserbench.sim.poisson`, exact; the read
    noise's normal, :mod:`laserbench.sim.ziggurat`); the rare further draws of their slow paths
    come from ``rng`` in pixel order. One compiled loop (:func:`_read_out`) does the arithmetic, in float64 per pixel.
    """
    rate = np.asarray(rate_e_s)
    if rate.dtype not in (np.float32, np.float64):
        rate = rate.astype(np.float64)
    rate = np.ascontiguousarray(rate)
    if not np.isfinite(rate).all():  # the sampler's loops need a finite mean
        raise ValueError("expose: the electron rate holds NaN or infinite values")
    fpn = fixed_pattern(sensor, rate.shape)
    state = seed_state(rng)
    dn = np.empty(rate.shape, np.uint8 if sensor.bits == 8 else np.uint16)
    electrons = np.empty(rate.shape, np.float32)
    none = np.zeros(1)
    prnu, dark, offset = ((none, none, none) if fpn is None else
                          (fpn[0].reshape(-1), fpn[1].reshape(-1), fpn[2].reshape(-1)))
    _read_out(rate.reshape(-1), float(exposure_s), float(sensor.dark_current_e_s),
              fpn is not None, prnu, dark, offset, float(sensor.full_well_e),
              float(sensor.read_noise_e), float(conversion_gain(sensor, gain)),
              float(sensor.black_level_dn), float(sensor.dn_max), state, KI, WI, FI, rng,
              dn.reshape(-1), electrons.reshape(-1))
    return Exposure(dn, electrons, exposure_s, gain)


@numba.njit(cache=True, nogil=True)
def _mean_e(rate, i, exposure_s, dark_e_s, has_fpn, prnu, dark):
    """Mean collected electrons of pixel i (signal and dark current, the fixed pattern's
    response and dark offset), >= 0."""
    if has_fpn:
        mean = (rate[i] * prnu[i] + max(dark_e_s + dark[i], 0.0)) * exposure_s
    else:
        mean = (rate[i] + dark_e_s) * exposure_s
    return max(mean, 0.0)


@numba.njit(cache=True, nogil=True)
def _read_out(rate, exposure_s, dark_e_s, has_fpn, prnu, dark, offset, full_well, read_noise_e,
              dn_per_e, black_dn, dn_max, state, ki, wi, fi, rng, dn, electrons):
    """:func:`expose`'s arithmetic on flat (N,) arrays: mean electrons, Poisson deviate, full
    well, read noise, row/column offsets, conversion gain, black level, rounding half to even
    and clipping into ``dn``; the clipped electrons into ``electrons``. ``state``: the
    xoshiro256** state whose next three words are each pixel's Poisson normal, Poisson uniform
    and read-noise normal words."""
    for i in range(rate.size):
        w_z, w_u, w_r = next_word(state), next_word(state), next_word(state)
        mean = _mean_e(rate, i, exposure_s, dark_e_s, has_fpn, prnu, dark)
        k, ok = fast_deviate(mean, w_z, w_u, ki, wi)
        if not ok:  # small means by inversion, the slow steps of PD and of the ziggurat
            k = slow_deviate(mean, w_z, w_u, ki, wi, fi, rng)
        z, ok_z = fast_normal(w_r, ki, wi)
        if not ok_z:
            z = slow_normal(w_r, ki, wi, fi, rng)
        e = min(k, full_well)
        electrons[i] = e
        read = e + read_noise_e * z + (offset[i] if has_fpn else 0.0)
        dn[i] = min(max(np.rint(black_dn + read * dn_per_e), 0.0), dn_max)


def warm_up(sensor: SensorSpec) -> None:
    """Compile, or load from numba's cache, the read-out's kernels for the array types a render's
    read-out passes them (float32 passes strided as ``FrameRenderer.passes`` gives them, the
    ``sensor``'s DN type and fixed pattern), in the calling thread. ``render_sequence`` calls it
    before its read-out thread starts, so that numba's LLVM does not compile in one thread while
    Mitsuba's drjit compiles in another (two LLVM instances in one process)."""
    a = np.zeros((2, 2, 3), np.float32)
    factor = np.ones((2, 2), np.float32)
    out = np.empty((2, 2), np.float32)
    _radiance_rate(a[..., 0], a[..., 1], a[..., 2], 1.0, True, factor, out)
    expose(out, 1e-3, 1.0, sensor, np.random.default_rng(0))


class AutoExposure:
    """A camera's auto exposure: steer the mean DN toward ``auto_target_dn``.

    After each frame the product exposure x gain *that frame was taken with* is multiplied by
    ``(target / mean)^damping``; the exposure takes it up to ``exposure_max_s``, the analog
    gain the rest up to ``max_gain``. Saturated frames (mean near DN_max) are pulled down hard,
    as real controllers do. With ``sensor.exposure_s`` set, the exposure is fixed and the
    controller does nothing. With ``sensor.timing = "mt9v022"`` every setting is a whole number
    of rows and a gain step of the sensor, and a decision from frame n applies to frame n + 2
    (:mod:`laserbench.sim.sensor_timing`); ``exposure_s`` and ``gain`` are always the setting
    of the next frame to be exposed.
    """

    def __init__(self, sensor: SensorSpec, damping: float = 0.7):
        from collections import deque

        from laserbench.sim.sensor_timing import Mt9v022Timing

        self.sensor = sensor
        self.damping = damping
        self.fixed = sensor.exposure_s is not None
        self.timing = (Mt9v022Timing(pixel_clock_hz=sensor.pixel_clock_hz,
                                     horizontal_blanking_px=sensor.horizontal_blanking_px)
                       if sensor.timing == "mt9v022" else None)
        start = sensor.exposure_s if self.fixed else min(4e-3, sensor.exposure_max_s)
        self.exposure_s, self.gain = self._quantised(start, sensor.gain)
        lag = self.timing.latency_frames - 1 if self.timing is not None else 0
        self._pending = deque([(self.exposure_s, self.gain)] * lag)

    def _quantised(self, exposure_s: float, gain: float) -> tuple[float, float]:
        if self.timing is None:
            return float(exposure_s), float(gain)
        from laserbench.sim.sensor_timing import quantise_gain

        t = self.timing
        rows = t.rows_for(exposure_s, None if self.fixed else self.sensor.exposure_max_s)
        return t.exposure_of(rows), quantise_gain(gain, self.sensor.max_gain)

    def _set_product(self, product: float) -> None:
        s = self.sensor
        product = float(np.clip(product, s.exposure_min_s * s.gain, s.exposure_max_s * s.max_gain))
        exposure = float(np.clip(product / s.gain, s.exposure_min_s, s.exposure_max_s))
        if self.timing is not None:  # exposure first, in whole rows; the gain makes up the rest
            exposure = self._quantised(exposure, s.gain)[0]
        gain = float(np.clip(product / exposure, s.gain, s.max_gain))
        setting = self._quantised(exposure, gain)
        self._pending.append(setting)
        self.exposure_s, self.gain = self._pending.popleft()

    def update(self, mean_dn: float) -> None:
        """Adjust from this frame's mean level ``mean_dn`` (the frame just exposed with
        ``exposure_s`` and ``gain``)."""
        if self.fixed:
            return
        s = self.sensor
        signal = max(mean_dn - s.black_level_dn, 0.5)
        ratio = (s.auto_target_dn - s.black_level_dn) / signal
        if mean_dn >= 0.98 * s.dn_max:
            ratio = min(ratio, 0.25)
        self._set_product(self.exposure_s * self.gain * ratio ** self.damping)

    def settle(self, rate_e_s: np.ndarray, iterations: int = 30) -> None:
        """Converge on a scene before the first recorded frame (the camera was already running)."""
        if self.fixed:
            return
        for _ in range(iterations):
            self.update(float(expected_dn(rate_e_s, self.exposure_s, self.gain, self.sensor).mean()))



# --------------------------------------------------------------------------- the read-out
@dataclass(frozen=True, eq=False)
class Passes:
    """Linear light of one exposure on the real camera's pixels, per light group.

    Each (H, W) float32 is the scene's electron radiance in e-/(s m^2 sr): the band-weighted
    radiance the pixel sees (module docstring, step 1). The renderer
    (:class:`laserbench.sim.render.backend.FrameRenderer`) produces them; :class:`Readout`
    turns them into an electron rate and DN.
    """

    sun: np.ndarray
    sky: np.ndarray
    laser: np.ndarray


@dataclass(frozen=True, eq=False)
class Readout:
    """The camera from radiance passes to DN: camera equation, PSF, exposure (steps 2-4).

    Attributes
    ----------
    sensor : the sensor (noise, full well, ADC, auto exposure limits).
    blur_sigma_px : std of the Gaussian point-spread function, px.
    factor : (H, W) camera-equation factor pi T cos^4(alpha) A / (4 N^2), m^2 sr.
    """

    sensor: SensorSpec
    blur_sigma_px: float
    factor: np.ndarray

    @classmethod
    def of(cls, camera: Camera, optics: OpticsSpec, sensor: SensorSpec) -> "Readout":
        """The read-out of ``camera`` behind ``optics`` on ``sensor``."""
        return cls(sensor, optics.blur_sigma_px, camera_equation_factor(camera, optics, sensor))

    @classmethod
    def for_scene(cls, scene) -> "Readout":
        """The read-out of a :class:`laserbench.sim.scene.description.Scene`'s camera."""
        return cls.of(scene.camera, scene.optics, scene.sensor)

    def rate(self, passes: Passes, lasers_on: bool = True, ambient_scale: float = 1.0,
             dtype=np.float32) -> np.ndarray:
        """(H, W) pixel electron rate, e-/s: ``blur((s (L_sun + L_sky) + L_laser) F)``.

        Parameters
        ----------
        passes : electron radiance of each light group, e-/(s m^2 sr).
        lasers_on : False leaves the laser group out (a "lasers off" exposure).
        ambient_scale : s, factor on the sun and sky groups: their radiance is linear in the
            illuminance at fixed spectra and geometry, so another illuminance is a read-out of the
            same render.
        dtype : precision of the result: float32 is the passes' (and the EXR rate channel's),
            used by ``render`` and the mission; the sweep's rescaled read-outs keep float64.
        """
        if np.dtype(dtype) == np.float32:  # one compiled pass, then the float32 blur
            out = np.empty(self.factor.shape, np.float32)
            _radiance_rate(passes.sun, passes.sky, passes.laser, float(ambient_scale),
                           bool(lasers_on), self._factor32, out)
            return blur(out, self.blur_sigma_px)
        radiance = ambient_scale * (passes.sun + passes.sky)
        if lasers_on:
            radiance = radiance + passes.laser
        return blur(radiance * self.factor, self.blur_sigma_px).astype(dtype, copy=False)

    @cached_property
    def _factor32(self) -> np.ndarray:
        return np.ascontiguousarray(self.factor, np.float32)

    def sequence(self, sensor: SensorSpec | None = None) -> "ExposureSequence":
        """A fresh :class:`ExposureSequence` on this read-out's sensor (or on ``sensor``)."""
        return ExposureSequence(self.sensor if sensor is None else sensor)


@numba.njit(cache=True, nogil=True)
def _radiance_rate(sun, sky, laser, ambient_scale, lasers_on, factor, out):
    """``out = (s (L_sun + L_sky) [+ L_laser]) F`` in float32, (H, W) (strided passes allowed)."""
    H, W = out.shape
    s = np.float32(ambient_scale)
    for i in range(H):
        for j in range(W):
            r = s * (sun[i, j] + sky[i, j])
            if lasers_on:
                r = r + laser[i, j]
            out[i, j] = r * factor[i, j]


class ExposureSequence:
    """The exposures of one camera in time order, under one :class:`AutoExposure`.

    The controller settles on the first exposure's rate (the camera was already running when
    recording began), then is updated with each exposure's mean DN, so exposure k + 1 uses the
    exposure time and gain that exposure k's level asked for. A single exposure is a sequence of
    one. With ``sensor.exposure_s`` set, every exposure uses it.
    """

    def __init__(self, sensor: SensorSpec):
        self.sensor = sensor
        self.auto = AutoExposure(sensor)
        self._settled = False

    def expose(self, rate_e_s: np.ndarray, rng: np.random.Generator) -> Exposure:
        """Read out the next exposure of the electron-rate image ``rate_e_s`` (H, W), e-/s."""
        if not self._settled:
            self.auto.settle(rate_e_s)
            self._settled = True
        exp = expose(rate_e_s, self.auto.exposure_s, self.auto.gain, self.sensor, rng)
        self.auto.update(float(exp.dn.mean()))
        return exp


# --------------------------------------------------------------------------- lens distortion
#: Render-camera pixels per real pixel along each axis on the distortion path (shrinks the
#: resampling's own blur: the render box and the bilinear tent add (1/12 + 1/6)/s^2 px^2).
DISTORTION_SUPERSAMPLE = 2
#: Largest angle off the optical axis a rendered pixel may see, deg: the pinhole render pass
#: grows as tan of it (a fisheye beyond this needs a cube-map renderer, not built).
MAX_RENDER_FIELD_DEG = 72.0
#: Sub-samples per real pixel along each axis in the footprint average. 4 left a sharp dot
#: (no blur) 25 deg off the axis of a fisheye 1-2 % short of its light (aliasing of the
#: bilinear samples where the footprint spans more than two render pixels); 6 leaves <= 0.5 %
#: (tests/test_distortion.py). Used only by cameras with distortion or fx != fy.
FOOTPRINT_SUBSAMPLES = 6


def distortion_jacobian_fd(camera: Camera, x: np.ndarray, y: np.ndarray, step: float = 1e-6
                           ) -> np.ndarray:
    """(..., 2, 2) d(x_d, y_d)/d(x, y) of :func:`laserbench.algorithms.geometry.distort` at
    undistorted normalised (x, y), by central differences (agrees with the analytic
    :func:`laserbench.algorithms.geometry.distortion_jacobian` to ~1e-10; the renders were
    recorded with this one, and the same seed keeps the same bytes)."""
    cols = []
    for dx, dy in ((step, 0.0), (0.0, step)):
        xp, yp = distort(camera, x + dx, y + dy)
        xm, ym = distort(camera, x - dx, y - dy)
        cols.append(np.stack([(xp - xm) / (2 * step), (yp - ym) / (2 * step)], -1))
    return np.stack(cols, -1)


def area_ratio(camera: Camera) -> np.ndarray:
    """(H, W) J = fx fy |det d(x, y)/d(u, v)|: the area of the ideal (rectilinear) image plane
    whose light a real pixel collects, in pixel areas (1 without distortion).

    A lens that compresses the field (barrel distortion, a fisheye) puts more of the ideal
    image's light into one pixel: the pixel's irradiance is the pinhole camera equation's times
    J (energy conservation). From the forward model, J = 1 / |det d(x_d, y_d)/d(x, y)|.
    """
    if not camera.has_distortion:
        return np.ones((camera.height, camera.width))
    return 1.0 / np.abs(np.linalg.det(distortion_jacobian_fd(camera, *pixel_rays(camera))))


@dataclass(frozen=True, eq=False)
class RenderCamera:
    """The ideal square-pixel pinhole camera the renderer uses, and the resampling to the real one.

    When the real camera has fx == fy and no distortion, the render camera *is* the real camera
    and ``maps`` is None. Otherwise the render camera has focal length
    f = :data:`DISTORTION_SUPERSAMPLE` x max(fx, fy) and a size covering the real camera's
    field, and ``maps`` (K, H, W, 2) float32 give, for K sub-samples on a regular grid inside
    each real pixel, the render-camera point it sees: the real pixel's footprint mapped through
    the inverse lens model (to first order about the pixel centre, where the model is smooth).
    :meth:`remap` averages the radiance over the footprint (bilinear samples, so the resampling
    conserves light); the footprint's *area*, which changes the irradiance, is in
    :func:`camera_equation_factor` (:func:`area_ratio`).
    """

    camera: Camera
    maps: np.ndarray | None = None

    @property
    def map_x(self) -> np.ndarray | None:
        """(H, W) render-camera u seen by each real pixel's centre (None: no resampling)."""
        return None if self.maps is None else self.maps.mean(axis=0)[..., 0]

    @property
    def map_y(self) -> np.ndarray | None:
        """(H, W) render-camera v seen by each real pixel's centre (None: no resampling)."""
        return None if self.maps is None else self.maps.mean(axis=0)[..., 1]

    @cached_property
    def operator(self):
        """The resampling as one sparse matrix (:func:`laserbench.sim.resample.footprint_operator`,
        built on first use: ~0.2 s at 752 x 480)."""
        return footprint_operator(self.maps, (self.camera.height, self.camera.width))

    def remap(self, image: np.ndarray) -> np.ndarray:
        """Mean radiance over each real pixel's footprint of a render-camera image
        (H_r, W_r[, C]) float32, on the real camera's pixels (H, W[, C]): the mean of the K
        bilinear samples (replicated borders), as one sparse product (:attr:`operator`)."""
        if self.maps is None:
            return image
        return apply_operator(self.operator, image, self.maps.shape[1:3])


@lru_cache(maxsize=2)
def render_camera_from_camera(camera: Camera) -> RenderCamera:
    """The :class:`RenderCamera` of ``camera`` (identity when square pixels, no distortion);
    the last two are kept in the process: with distortion their maps and operator take ~1 s and
    ~165 MB at 752 x 480, and every renderer of a dataset's sequences has the same camera."""
    if camera.fx == camera.fy and not camera.has_distortion:
        return RenderCamera(camera)
    xn, yn = pixel_rays(camera)
    # the renderer's pinhole pass must cover the whole field (a fisheye's can reach 90 deg)
    r = np.hypot(xn, yn)
    if not np.all(np.isfinite(r)) or np.degrees(np.arctan(r.max())) > MAX_RENDER_FIELD_DEG:
        from laserbench.algorithms.errors import BadInput

        widest = np.degrees(np.arctan(np.nanmax(r))) if np.any(np.isfinite(r)) else 90.0
        raise BadInput(f"the lens model sees {widest:.1f} deg off the axis at the image's edge "
                       f"(or points it cannot map); the renderer covers up to "
                       f"{MAX_RENDER_FIELD_DEG:g} deg", field="camera")
    f = DISTORTION_SUPERSAMPLE * max(camera.fx, camera.fy)
    margin = 2.0 * DISTORTION_SUPERSAMPLE
    cx = margin - f * xn.min()
    cy = margin - f * yn.min()
    width = int(math.ceil(cx + f * xn.max() + margin)) + 1
    height = int(math.ceil(cy + f * yn.max() + margin)) + 1
    rc = Camera(width=width, height=height, fx=f, fy=f, cx=cx, cy=cy)
    # d(x, y)/d(u, v) at each pixel centre: the inverse of d(u, v)/d(x, y) = diag(fx, fy) D
    D = (distortion_jacobian_fd(camera, xn, yn) if camera.has_distortion
         else np.broadcast_to(np.eye(2), xn.shape + (2, 2)))
    inv = np.linalg.inv(np.array([camera.fx, camera.fy])[:, None] * D)  # (H, W, 2, 2)
    n = FOOTPRINT_SUBSAMPLES
    offs = (np.arange(n) + 0.5) / n - 0.5
    centre = np.stack([cx + f * xn, cy + f * yn], -1)
    maps = [centre + f * (inv @ np.array([du, dv])) for dv in offs for du in offs]
    return RenderCamera(rc, np.asarray(maps, np.float32))

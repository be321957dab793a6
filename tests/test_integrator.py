"""The ``laser_direct`` integrator alone (sim/render/integrator.py), on scenes built here, against
closed forms: a Lambertian plane under a directional light, under an open sky, and under a
square ceiling (the view factor of a parallel square, from the heat-transfer tables)."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.render

backend = pytest.importorskip("laserbench.sim.render.backend")


@pytest.fixture(scope="module")
def mi():
    variant = backend.select_variant("llvm_ad_rgb")
    if variant == "scalar_rgb":
        pytest.skip("laser_direct runs in the LLVM variant only (no usable libLLVM)")
    import mitsuba

    return mitsuba


RHO = 0.6  # albedo of the floor


def _render(mi, *, ceiling_half: float | None = None, part: str = "all", sky: float = 0.0,
            sun=None, spp: int = 16, sky_samples: int = 8) -> np.ndarray:
    """(16, 16, 3) render of a floor at z = 1 (normal along -e3, world up) seen from z = 0.5
    looking down +z with a narrow field (+-1 cm of floor), optionally under a square ceiling of
    half-size ``ceiling_half`` at z = 0 and a directional ``sun`` = (direction, irradiance)."""
    from laserbench.sim.render import integrator

    assert integrator.VARIANT == mi.variant()
    T = mi.ScalarTransform4f
    floor = {"type": "rectangle", "to_world": T().translate([0, 0, 1.0]).scale(50.0),
             "bsdf": {"type": "twosided", "bsdf": {"type": "diffuse",
                                                   "reflectance": {"type": "rgb", "value": RHO}}}}
    d = {"type": "scene", "floor": floor,
         "integrator": {"type": "laser_direct", "sky": sky, "sky_samples": sky_samples,
                        "part": part},
         "sensor": {"type": "perspective", "fov": 2 * math.degrees(math.atan(0.01 / 0.5)),
                    "to_world": T().translate([0, 0, 0.5]),
                    "film": {"type": "hdrfilm", "width": 16, "height": 16,
                             "rfilter": {"type": "box"}},
                    "sampler": {"type": "independent", "sample_count": spp}}}
    if ceiling_half is not None:
        d["ceiling"] = {"type": "rectangle", "to_world": T().scale([ceiling_half, ceiling_half, 1])}
    if sun is not None:
        d["sun"] = {"type": "directional", "direction": list(sun[0]),
                    "irradiance": {"type": "rgb", "value": [sun[1], 0.0, 0.0]}}
    return np.array(mi.render(mi.load_dict(d), seed=3), dtype=float)


def _parallel_square_view_factor(a: float, c: float) -> float:
    """View factor from a differential area to a parallel square of half-size a centred at
    height c above it: four corner rectangles A = B = a/c,
    F = (1/2pi) [A/sqrt(1+A^2) atan(B/sqrt(1+A^2)) + B/sqrt(1+B^2) atan(A/sqrt(1+B^2))] each."""
    A = B = a / c
    corner = (A / math.sqrt(1 + A * A) * math.atan(B / math.sqrt(1 + A * A))
              + B / math.sqrt(1 + B * B) * math.atan(A / math.sqrt(1 + B * B))) / (2 * math.pi)
    return 4 * corner


def test_registered_once_at_import(mi):
    """Importing the module registers ``laser_direct``; select_variant keeps the same class."""
    from laserbench.sim.render import integrator

    cls = integrator.LaserDirect
    backend.select_variant("llvm_ad_rgb")
    assert integrator.LaserDirect is cls
    assert isinstance(mi.load_dict({"type": "laser_direct"}), mi.SamplingIntegrator)


def test_directional_light_on_a_lambertian_plane(mi):
    """L = rho E cos(theta_i) / pi in the sun channel, noise-free (one shadow ray per delta
    light; 1e-5: float32)."""
    theta = math.radians(35.0)
    img = _render(mi, sun=((math.sin(theta), 0.0, math.cos(theta)), 2.0))
    np.testing.assert_allclose(img[..., 0], RHO * 2.0 * math.cos(theta) / math.pi, rtol=1e-5)
    assert np.all(img[..., 1:] == 0.0)


def test_open_sky_has_no_noise(mi):
    """A level plane under an open sky of radiance s: L = rho s exactly (the control variate
    leaves no noise on open surfaces; 1e-6: float32)."""
    img = _render(mi, sky=1.5)
    np.testing.assert_allclose(img[..., 1], RHO * 1.5, rtol=1e-6)


def test_ceiling_blocks_its_view_factor_of_the_sky(mi):
    """Under a square ceiling the sky term is rho s (1 - F), F the differential view factor of the
    parallel square (closed form); 'direct' + 'occlusion' = 'all'. 1 %: 16 x 16 px x 64 spp x 8
    cosine rays, whose relative standard error on the mean is below 0.2 %."""
    a, c, s = 0.5, 1.0, 1.0
    F = _parallel_square_view_factor(a, c)
    assert 0.1 < F < 0.5  # the test means something: a good part of the sky is blocked
    full = _render(mi, ceiling_half=a, sky=s, spp=64)[..., 1]
    assert full.mean() == pytest.approx(RHO * s * (1 - F), rel=0.01)
    direct = _render(mi, ceiling_half=a, sky=s, part="direct")[..., 1]
    occl = _render(mi, ceiling_half=a, sky=s, part="occlusion", spp=64)[..., 1]
    np.testing.assert_allclose(direct, RHO * s, rtol=1e-6)  # the analytic horizon term alone
    assert direct.mean() + occl.mean() == pytest.approx(full.mean(), rel=0.01)

"""Defocus (sim/optics/psf.py): the blur circle against the thin lens's similar triangles written
here, the pillbox's second moment, and a rendered dot at 0.3 m with the lens focused at 1 m."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from laserbench.algorithms.io import Camera, Rig
from laserbench.sim.optics.psf import blur_circle_px, pillbox


@pytest.mark.parametrize("depth", [0.3, 0.7, 1.0, 2.0])
def test_blur_circle_is_the_thin_lens_cone_cut_by_the_sensor(depth):
    f, N, focus, pitch = 3.907e-3, 2.0, 1.0, 6e-6
    v = 1.0 / (1.0 / f - 1.0 / depth)       # image of the point
    v_s = 1.0 / (1.0 / f - 1.0 / focus)     # the sensor, where the focus distance images
    c = (f / N) * abs(v_s - v) / v          # the cone from the aperture cut at the sensor
    assert blur_circle_px(3.907, N, focus, depth, 6.0) == pytest.approx(c / pitch, rel=1e-9,
                                                                      abs=1e-12)


def test_pillbox_has_the_discs_second_moment():
    for d in (3.0, 5.0, 8.0):
        k = pillbox(d).astype(float)
        x = np.arange(k.shape[0]) - (k.shape[0] - 1) / 2.0
        var = float(np.sum(k.sum(axis=0) * x * x))
        assert k.sum() == pytest.approx(1.0, abs=1e-6)
        # r^2/4 of the disc; area sampling on the pixel grid adds ~3 % at 3 px, less above
        assert var == pytest.approx((d / 2.0) ** 2 / 4.0, rel=0.05)
    assert pillbox(0.05) is None


@pytest.mark.render
def test_a_dot_at_0p3m_is_blurred_by_the_defocus_disc():
    backend = pytest.importorskip("laserbench.sim.render.backend")
    from laserbench.sim.scene.description import (OpticsSpec, PlatformSpec, Scene,
                                                  lighting_preset)
    from laserbench.sim.scene.pose import Pose, nominal_position

    cam = Camera(width=96, height=96, fx=651.13, fy=651.13, cx=47.5, cy=47.5)
    base = Scene(rig=Rig(cam, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])),
                 lighting=lighting_preset("dark"),
                 platform=PlatformSpec(texture="uniform", size_m=(2.0, 2.0), support=False),
                 optics=OpticsSpec(vignetting=False, blur_sigma_px=0.0),
                 hover=replace(Scene().hover, altitude_m=0.3),
                 render=replace(Scene().render, laser_spp=64))
    pose = Pose(np.eye(3), nominal_position(base))
    moments = []
    for focus in (None, 1.0):
        sc = replace(base, optics=replace(base.optics, focus_m=focus))
        img = backend.FrameRenderer(sc).passes(pose, seed=2).laser.astype(float)
        x = np.arange(96) - 47.5
        tot = img.sum()
        mx = img.sum(0) @ x / tot
        moments.append((tot, float(img.sum(0) @ (x - mx) ** 2 / tot)))
    c = blur_circle_px(sc.focal_length_mm, 2.0, 1.0, 0.3, 6.0)
    assert 2.5 < c < 3.5
    assert moments[1][0] == pytest.approx(moments[0][0], rel=1e-3)  # light is kept
    assert moments[1][1] - moments[0][1] == pytest.approx((c / 2) ** 2 / 4, rel=0.1)

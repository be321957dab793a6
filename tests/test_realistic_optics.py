"""The "realistic optics" scene (scenes/realistic_optics.toml) and the --scene flags of the
scripts that rerun the headline numbers with it (docs/hover.md, docs/sunlight.md)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from laserbench.sim.scene.description import SCENES_DIR, load_scene

ROOT = Path(__file__).resolve().parent.parent
REALISTIC = SCENES_DIR / "realistic_optics.toml"


def test_realistic_scene_turns_on_the_opt_in_models_and_nothing_else():
    """Every opt-in model the reruns name is on; the physical parameters are the default
    scene's (lens, sensor, laser power, lighting)."""
    real, default = load_scene(REALISTIC), load_scene(SCENES_DIR / "default.toml")
    assert real.optics.speckle and real.optics.diffraction and real.optics.focus_m == 1.0
    assert real.sensor.timing == "mt9v022" and real.vehicle.body
    assert real.laser.beam == "gaussian" and real.laser.ellipticity == 2.0
    assert real.laser.power_tolerance == 0.1
    for part in ("f_number", "transmission", "blur_sigma_px", "vignetting"):
        assert getattr(real.optics, part) == getattr(default.optics, part)
    for part in ("full_well_e", "read_noise_e", "dark_current_e_s", "auto_target_dn",
                 "exposure_min_s", "exposure_max_s"):
        assert getattr(real.sensor, part) == getattr(default.sensor, part)
    for part in ("power_w", "wavelength_nm", "exit_diameter_m", "divergence_mrad"):
        assert getattr(real.laser, part) == getattr(default.laser, part)
    assert real.lighting == default.lighting and real.filter == default.filter


@pytest.mark.parametrize("script", ["fig_hover.py", "sunlight_budget.py"])
def test_scripts_bad_scene_exit_2_with_one_line(tmp_path, script):
    bad = tmp_path / "bad.toml"
    bad.write_text("[optics]\nf_number = -1\n")
    for arg in (str(bad), str(tmp_path / "missing.toml")):
        res = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--scene", arg,
                              "--out", str(tmp_path / "o"), "--img", str(tmp_path / "i")]
                             if script == "fig_hover.py" else
                             [sys.executable, str(ROOT / "scripts" / script), "--scene", arg],
                             capture_output=True, text=True)
        assert res.returncode == 2, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1 and "--scene" in res.stderr
        assert not (tmp_path / "o").exists()


def test_sunlight_rendered_takes_the_scene_and_keeps_its_timing(monkeypatch):
    """``rendered(scene=...)`` renders from that scene (its speckle, body, beam) with its own
    timing unless one is given; the case's filter replaces the scene's."""
    import importlib.util

    from laserbench.sim.evaluate import sweep
    from laserbench.sim.optics.filter import BandPass

    spec = importlib.util.spec_from_file_location("sunlight_budget",
                                                  ROOT / "scripts" / "sunlight_budget.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    seen = []

    class _Stop(Exception):
        pass

    def fake_render_light(geom, frames, seed, spp=None, base=None):
        seen.append(base)
        raise _Stop

    monkeypatch.setattr(sweep, "render_light", fake_render_light)
    real = load_scene(REALISTIC)
    filt = BandPass(657.5, 30.0, 0.9, "flat_top", 2.0, "front")
    for timing, expected in ((None, "mt9v022"), ("continuous", "continuous")):
        with pytest.raises(_Stop):
            mod.rendered("sun", None, filt=filt, timing=timing, scene=real)
        base = seen[-1]
        assert base.sensor.timing == expected and base.filter == filt
        assert base.optics == real.optics and base.vehicle == real.vehicle
        assert base.laser == real.laser
    with pytest.raises(_Stop):
        mod.rendered("sun", 10.0)
    assert seen[-1].sensor.timing == "continuous" and not seen[-1].optics.speckle

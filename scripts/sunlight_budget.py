#!/usr/bin/env python3
"""Why sun defeats the threshold: the laser line against the ambient spectrum through QE and filter.

    .venv/bin/python scripts/sunlight_budget.py [--png docs/img/sun_spectrum.png] [--rendered]

Uses the renderer's own spectra and band weights (laserbench.sim.scene.spectra, laserbench.sim.sensor.group_weights) and the
default scene's laser, sensor and concrete reflectance. Prints, for each lighting preset and
band-pass filter, the electron radiance of sunlit/skylit level concrete and of a laser dot at
1 m (the laser's power spread evenly over its spot, diameter = exit diameter + divergence x
range, Lambertian), and their ratio: the dot's contrast over the floor before blur and noise.
This is a back-of-the-envelope check of what the rendered frames show (docs/sunlight.md
compares it with the peak and floor DN measured in rendered frames).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np


from laserbench.sim.scene import spectra  # noqa: E402
from laserbench.sim.optics.filter import BandPass
from laserbench.sim.scene.description import Scene, lighting_preset  # noqa: E402
from laserbench.sim.sensor import group_weights, spectral_weight  # noqa: E402


def budget(preset: str, fwhm_nm: float | None, range_m: float = 1.0, material="concrete",
           scene: Scene | None = None) -> dict:
    """Electron radiances (e-/(s m^2 sr), per unit albedo) of the floor and of a laser dot."""
    sc = scene or Scene()
    light = lighting_preset(preset)
    filt = BandPass(centre_nm=sc.laser.wavelength_nm, fwhm_nm=fwhm_nm)
    gw = group_weights(light, sc.laser, sc.sensor, filt, [material])
    k_sun, k_sky, k_las = gw.k[material]
    cos_sun = math.sin(math.radians(light.sun_elevation_deg))  # level floor
    L_floor = k_sun * gw.sun_e * cos_sun / math.pi + k_sky * gw.sky_e
    radius = 0.5 * (sc.laser.exit_diameter_m + sc.laser.divergence_mrad * 1e-3 * range_m)
    L_dot = k_las * sc.laser.power_w * gw.laser_e_per_j / (math.pi * math.pi * radius ** 2)
    return {"preset": preset, "filter_fwhm_nm": "none" if fwhm_nm is None else fwhm_nm,
            "lux": light.diffuse_lux + light.sun_lux * cos_sun,
            "floor_e": L_floor, "dot_e": L_dot, "dot_over_floor": L_dot / L_floor if L_floor else math.inf}


def rendered(preset: str, fwhm_nm: float | None, frames: int = 2, seed: int = 0) -> dict:
    """The same contrast measured in rendered frames (1 m over the 20 deg concrete platform).

    From the linear passes: laser radiance at each visible dot's brightest pixel over the
    ambient (sun + sky) radiance there; from the read-out (auto exposure): the dots' peak DN,
    the floor's median DN and its 99.9th percentile (the brightest texture), the exposure.
    """
    from laserbench.sim.evaluate.sweep import read_out, render_light

    g = dict(lighting=preset, texture="concrete", altitude_m=1.0, inclination_deg=20.0,
             bandpass_fwhm_nm=fwhm_nm)
    light = render_light(g, frames, seed)
    case = read_out(light, None, None, seed, g)
    ratios, peaks = [], []
    for k, p in enumerate(light.passes_on):
        amb = p.sun + p.sky
        for (u, v), vis in zip(case.uv_true[k], case.visible[k]):
            if not vis:
                continue
            u, v = int(round(u)), int(round(v))
            win = (slice(max(v - 3, 0), v + 4), slice(max(u - 3, 0), u + 4))
            j = np.unravel_index(np.argmax(p.laser[win]), p.laser[win].shape)
            ratios.append(p.laser[win][j] / max(amb[win][j], 1e-30))
            peaks.append(int(case.on[k][win].max()))
    off = np.concatenate([o.ravel() for o in case.off])
    return {"preset": preset, "filter_fwhm_nm": "none" if fwhm_nm is None else fwhm_nm,
            "dot_over_floor_median": float(np.median(ratios)),
            "dot_over_floor_min": float(np.min(ratios)),
            "dot_peak_dn_min": int(np.min(peaks)), "dot_peak_dn_median": float(np.median(peaks)),
            "saturated_dots": float(np.mean(np.array(peaks) >= 255)),
            "floor_dn_median": float(np.median(off)), "floor_dn_p999": float(np.percentile(off, 99.9)),
            "exposure_s": case.info["exposure_s"]}


def plot(path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = Scene()
    wl = spectra.WAVELENGTHS_NM
    qe = spectra.quantum_efficiency(sc.sensor.qe, wl)
    sun = spectra.source_shape("sun", wl)
    sky = spectra.source_shape("sky", wl)
    led = spectra.source_shape("led", wl)
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    for y, lab in ((sun, "sun (direct)"), (sky, "sky"), (led, "white LED (indoor)")):
        e = spectra.scale_to_lux(y, 1.0, wl) * qe * spectra.photons_per_joule(wl)
        ax.plot(wl, e / e.max(), label=f"{lab} x QE (electrons, normalised)")
    ax.plot(wl, qe / qe.max(), "k:", label="sensor QE (normalised)")
    for fwhm, st in ((40.0, "--"), (10.0, "-")):
        t = BandPass(centre_nm=sc.laser.wavelength_nm, fwhm_nm=fwhm).transmission(wl)
        ax.plot(wl, t, "m" + st, lw=1, label=f"band-pass {fwhm:g} nm FWHM")
    ax.axvline(sc.laser.wavelength_nm, color="r", lw=2, label=f"laser {sc.laser.wavelength_nm:g} nm")
    ax.set_xlim(350, 1100)
    ax.set_xlabel("wavelength (nm)")
    ax.set_ylabel("relative")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("Where the sensor's electrons come from: ambient spectra through QE, "
                 "and the laser line", fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--png", default=None, help="also plot the spectra here")
    ap.add_argument("--rendered", action="store_true",
                    help="also measure the contrast in rendered frames (renders 16 exposures)")
    args = ap.parse_args(argv)
    print("| lighting | filter FWHM (nm) | ground lux | floor e-/(s m^2 sr) | dot e-/(s m^2 sr) "
          "| dot / floor |")
    print("|---|---|---|---|---|---|")
    for preset in ("indoor", "overcast", "shade", "sun"):
        for fwhm in (None, 40.0, 10.0):
            b = budget(preset, fwhm)
            print(f"| {preset} | {b['filter_fwhm_nm']} | {b['lux']:.0f} | {b['floor_e']:.3g} | "
                  f"{b['dot_e']:.3g} | {b['dot_over_floor']:.3g} |")
    if args.rendered:
        print()
        print("| lighting | filter FWHM (nm) | dot/floor radiance at the dot peak (median, min) "
              "| dot peak DN (min, median) | saturated dots | floor DN (median, 99.9 %) | exposure (s) |")
        print("|---|---|---|---|---|---|---|")
        for preset, fwhm in (("indoor", None), ("shade", None), ("sun", None), ("sun", 40.0),
                             ("sun", 10.0)):
            r = rendered(preset, fwhm)
            print(f"| {preset} | {r['filter_fwhm_nm']} | {r['dot_over_floor_median']:.3g}, "
                  f"{r['dot_over_floor_min']:.3g} | {r['dot_peak_dn_min']}, "
                  f"{r['dot_peak_dn_median']:.0f} | {100 * r['saturated_dots']:.0f} % | "
                  f"{r['floor_dn_median']:.0f}, {r['floor_dn_p999']:.0f} | {r['exposure_s']:.3g} |")
    if args.png:
        plot(args.png)
    return 0


if __name__ == "__main__":
    sys.exit(main())

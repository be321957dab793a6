"""The ``laser_direct`` integrator: direct light of every delta emitter plus a uniform sky.

A Mitsuba Python integrator defined and registered at import, as Mitsuba's own Python integrators
are (``mi.register_integrator`` in ``mitsuba/python/ad/integrators``); import it with a variant
set (:func:`laserbench.sim.render.backend.select_variant` does, and reloads it when the variant
changes). Scene dict: ``{"type": "laser_direct", "sky": X_sky, "sky_samples": n, "part": ...}``.

Every surface is taken as two-sided Lambertian, shaded only from the viewer's side:

- every delta light (the sun's ``directional`` emitter, each laser ``spot``) is evaluated with its
  own shadow ray, ``L = albedo/pi |cos| E``, instead of picking one at random, so the dots carry
  no light-selection noise;
- the sky / room light (RGB channel 1) has uniform radiance ``sky`` over the upper hemisphere
  (world up is -e3; below the horizon is ground, no sky light). Its visibility V = A - O, with A
  "above the horizon", whose cosine-weighted mean is known, ``(1 + cos tilt)/2``, and O "above
  but blocked", sampled by cosine-weighted rays: a control variate that leaves no noise on open
  surfaces. The rays of one sample shift one random point along a rank-1 lattice (Fibonacci
  sizes, else R2) so that they are stratified.

``part``: ``"all"`` (lights + sky), ``"direct"`` (delta lights + the analytic horizon term) or
``"occlusion"`` (the sampled occlusion correction alone, negative). direct + occlusion = all,
each unbiased, so the two can run at different sample counts. ``skip_top`` with ``top0..top3``
(unit normal p3 and offset p3 . c of the board's top plane, above which nothing lies) skips the
occlusion rays there. Interreflections are ignored (a few per cent of the ambient level).
"""
from __future__ import annotations

import drjit as dr
import mitsuba as mi

__all__ = ["VARIANT", "LaserDirect"]

if not mi.variant():
    raise ImportError("laserbench.sim.render.integrator needs a Mitsuba variant set first "
                      "(laserbench.sim.render.backend.select_variant)")

#: The Mitsuba variant the class below was defined under.
VARIANT = mi.variant()


def _lattice(k: int, n: int) -> tuple[float, float]:
    """k-th of n points of a 2-D rank-1 lattice: Fibonacci when n is one, else the R2 sequence."""
    fib = [1, 1, 2, 3, 5, 8, 13, 21, 34, 55, 89, 144]
    if n in fib[2:]:
        return (k / n, (k * fib[fib.index(n) - 1] % n) / n)
    a1, a2 = 0.7548776662466927, 0.5698402909980532  # R2 (plastic number)
    return ((k * a1) % 1.0, (k * a2) % 1.0)


class LaserDirect(mi.SamplingIntegrator):
    """Direct light of every delta emitter plus uniform sky radiance ``sky`` (RGB)."""

    def __init__(self, props):
        super().__init__(props)
        self.sky_samples = int(props.get("sky_samples", 4))
        self.sky = mi.Color3f(0.0, props.get("sky", 0.0), 0.0)
        self.has_sky = props.get("sky", 0.0) > 0
        # the board's top plane (unit normal p3, offset p3 . c): nothing in the scene is
        # above it, so its sky visibility is the analytic horizon term alone
        self.top = [props.get(f"top{i}", 0.0) for i in range(4)]
        self.skip_top = bool(props.get("skip_top", False))
        # "all": lights + sky; "direct": delta lights + the sky's analytic horizon term;
        # "occlusion": only the sky's sampled occlusion correction (negative). direct +
        # occlusion = all, each unbiased, so the two can run at different sample counts.
        self.part = props.get("part", "all")

    def sample(self, scene, sampler, ray, medium=None, active=True):
        si = scene.ray_intersect(ray, active)
        valid = si.is_valid()
        # every surface is two-sided Lambertian: look its albedo up once per sample and
        # shade each light with albedo/pi |cos|, lit only from the viewer's side
        albedo = si.bsdf(ray).eval_diffuse_reflectance(si, valid)
        n = si.sh_frame.n
        side = dr.sign(dr.dot(n, -ray.d))
        result = mi.Color3f(0.0)
        for emitter in (scene.emitters() if self.part != "occlusion" else []):
            # all delta lights, each with its own shadow ray
            ds, weight = emitter.sample_direction(si, mi.Point2f(0.5), valid)
            cos_i = dr.dot(n, ds.d) * side
            lit = valid & (cos_i > 0) & (dr.max(weight) > 0)
            occluded = scene.ray_test(si.spawn_ray_to(ds.p), lit)
            result += dr.select(lit & ~occluded, albedo * weight * (cos_i * dr.inv_pi), 0.0)
        if self.has_sky:
            # Sky / room light of uniform radiance over the upper hemisphere; below the
            # horizon is ground (no sky light). Visibility V = A - O with A = "above the
            # horizon", whose cosine-weighted mean is known, (1 + cos tilt)/2, and O =
            # "above but blocked", sampled: a control variate that leaves no noise on open
            # surfaces. Rays: cosine-weighted on the viewer's side, the k-th shifting one
            # random point along a rank-1 lattice (Fibonacci sizes, else R2) so that the rays
            # of a sample are stratified (repeated next_2d calls of Mitsuba's
            # low-discrepancy sampler return correlated points).
            n_side = n * side
            p_above = 0.5 * (1.0 - n_side.z)  # world up is -e3
            on_top = mi.Bool(False)
            if self.skip_top:
                off = (self.top[0] * si.p.x + self.top[1] * si.p.y + self.top[2] * si.p.z
                       - self.top[3])
                on_top = (dr.abs(off) < 1e-4) & (n_side.z < 0.0) & (si.p.z < -1e-3)
            if self.part != "occlusion":
                result += dr.select(valid, albedo * self.sky * p_above, 0.0)
            if self.part == "direct":
                return result, valid, []
            base = sampler.next_2d(valid)
            blocked = mi.Float(0.0)
            for k in range(self.sky_samples):
                g = _lattice(k, self.sky_samples)
                u = base + mi.Point2f(g[0], g[1])
                local = mi.warp.square_to_cosine_hemisphere(u - dr.floor(u))
                d = si.sh_frame.to_world(local) * side
                above = valid & (d.z < 0.0) & ~on_top
                hit = scene.ray_test(si.spawn_ray(d), above)
                blocked += dr.select(above & hit, 1.0, 0.0)
            result -= dr.select(valid, albedo * self.sky * (blocked / self.sky_samples), 0.0)
        return result, valid, []


mi.register_integrator("laser_direct", lambda props: LaserDirect(props))

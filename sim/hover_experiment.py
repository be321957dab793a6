"""The paper's hover experiment (Sec. V.B, Fig. 5) on rendered frames.

Set-up, as in the paper: the vehicle hovers over the inclined platform at 10, 20 and 30 deg with
the paper's camera and eight-laser rig, indoors, while small disturbances move it (the renderer's
Ornstein-Uhlenbeck hover model, :mod:`sim.pose`); the paper's detector (global threshold,
contours, centroids) finds the dots and the batch estimator (Eqs. 24-27) fits one (h, p3) to all
frames. The errors are the paper's: e_h = h_v - h_est and e_p = acos(p3_v . p3_est), where h_v
is the true altitude averaged over the frames (the estimator fits one h to the hover).

Two cases:

(a) **Perfect knowledge**: the estimator gets the rig the frames were rendered with and the
    true attitude R of every frame. What remains is detection (centroid) error and the hover
    drift around the single fitted h.
(b) **Motion-capture-sized errors** (:class:`ErrorModel`), drawn afresh in each of ``trials``
    Monte Carlo trials and applied to the same detections: a calibration error of every laser
    (position r_j, direction l_j through its Eq. (20) angles delta_j, eps_j), a constant
    camera-to-body misalignment, and per-frame attitude noise. The values are chosen from what
    the hardware implies (see :class:`ErrorModel`), not fitted to the paper's result.

The paper flew one calibration and one hover per inclination and reports the worst case over the
three: |e_h| <= 1.6 cm (about 2.1 %) and e_p <= 2.2 deg. Each Monte Carlo trial here is one such
campaign (one calibration error, one misalignment, three hovers), so the distribution of the
worst case over the three inclinations is what compares with the paper's numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from algorithms.frames import exp_so3
from algorithms.io import MeasurementFrame, Rig

#: The paper's reported worst case (Sec. V.B): altitude error 1.6 cm, about 2.1 %; normal 2.2 deg.
PAPER_MAX_E_H_M = 0.016
PAPER_MAX_E_H_PCT = 2.1
PAPER_MAX_E_P_DEG = 2.2

#: Hover altitude: the paper's two altitude figures give h = 1.6 cm / 2.1 % = 0.76 m.
PAPER_HOVER_ALTITUDE_M = 0.76


@dataclass(frozen=True)
class ErrorModel:
    """Errors of the paper's motion-capture set-up, all zero-mean Gaussian, 1-sigma per axis.

    Attributes
    ----------
    r_sigma_m : laser position error per component of r_j, m. The lasers sit in 3-D-printed
        mounts whose positions the calibration (Eqs. 22-23) fits; 1 mm is the printing and
        mounting tolerance of such parts.
    angle_sigma_deg : error of each Eq. (20) angle delta_j and eps_j of l_j, deg. A fit of 800
        frames leaves a statistical error far below this; 0.2 deg is the size of the systematic
        errors the paper's rigid-rig model cannot absorb (pointer beam vs housing axis, mount
        flex).
    misalignment_sigma_deg : constant rotation between the camera frame and the body frame the
        motion capture reports (markers placed by hand, the camera in a printed mount), per
        axis, deg; drawn once per trial.
    attitude_noise_deg : per-frame attitude noise of the recorded R (motion-capture jitter and
        the camera-to-Vicon time offset during the hover's rotation), per axis, deg.
    """

    r_sigma_m: float = 1.0e-3
    angle_sigma_deg: float = 0.2
    misalignment_sigma_deg: float = 0.3
    attitude_noise_deg: float = 0.2

    @classmethod
    def zero(cls) -> "ErrorModel":
        return cls(0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class HoverConfig:
    """The experiment's settings (defaults: the paper's Sec. V.B).

    Attributes
    ----------
    inclinations_deg : platform inclinations, deg.
    altitude_m : nominal hover altitude h, m.
    frames : frames per hover (the paper's camera ran 16 frames/s; 32 frames are 2 s).
    lighting, texture : scene presets (the paper flew indoors over a wooden platform).
    spp : samples per pixel of the render.
    seed : spec seed of the hover dataset.
    trials : Monte Carlo trials of case (b).
    errors : the error model of case (b).
    error_seed : seed of the Monte Carlo draws.
    method : detector (the paper's ``threshold``).
    """

    inclinations_deg: tuple[float, ...] = (10.0, 20.0, 30.0)
    altitude_m: float = PAPER_HOVER_ALTITUDE_M
    frames: int = 32
    lighting: str = "indoor"
    texture: str = "plywood"
    spp: int = 4
    seed: int = 2016
    trials: int = 200
    errors: ErrorModel = ErrorModel()
    error_seed: int = 5
    method: str = "threshold"

    def spec_dict(self) -> dict:
        """The dataset spec (sim.dataset) of the hover renders."""
        return {"seed": self.seed, "frames_per_sequence": self.frames, "name": "hover_paper",
                "scene": {"altitude": self.altitude_m, "lighting": self.lighting,
                          "texture": self.texture, "spp": self.spp},
                "grid": {"inclination_deg": [float(x) for x in self.inclinations_deg]}}


# --------------------------------------------------------------------------- perturbations
def perturb_rig(rig: Rig, model: ErrorModel, rng: np.random.Generator) -> Rig:
    """The rig a calibration with ``model``'s errors would report.

    r_j gets N(0, r_sigma^2) per component; l_j is rebuilt by Eq. (20) from its angles
    delta_j, eps_j, each shifted by N(0, angle_sigma^2).
    """
    from algorithms.geometry import angles_from_l, l_from_angles

    n = rig.n
    dr = rng.normal(0.0, model.r_sigma_m, (n, 3))
    delta, eps = angles_from_l(rig.l)
    sig = math.radians(model.angle_sigma_deg)
    l_hat = l_from_angles(delta + rng.normal(0.0, sig, n), eps + rng.normal(0.0, sig, n))
    return Rig(rig.camera, rig.r + dr, l_hat)


def draw_misalignment(model: ErrorModel, rng: np.random.Generator) -> np.ndarray:
    """Constant camera-to-body misalignment b (3,), a rotation vector in rad."""
    return rng.normal(0.0, math.radians(model.misalignment_sigma_deg), 3)


def perturb_attitudes(R: np.ndarray, b: np.ndarray, model: ErrorModel,
                      rng: np.random.Generator) -> np.ndarray:
    """Recorded attitudes R~_k = R_k exp(hat(b)) exp(hat(w_k)) (body-side errors).

    Parameters
    ----------
    R : (m, 3, 3) true body-to-world attitudes.
    b : (3,) constant misalignment, rotation vector, rad (:func:`draw_misalignment`).
    model : ``attitude_noise_deg`` sets the per-frame noise w_k ~ N(0, sigma^2 I), rad.
    rng : generator of the w_k.

    Returns
    -------
    (m, 3, 3) recorded attitudes.
    """
    w = rng.normal(0.0, math.radians(model.attitude_noise_deg), (R.shape[0], 3))
    return R @ exp_so3(b)[None] @ exp_so3(w)


# --------------------------------------------------------------------------- one hover
@dataclass(frozen=True, eq=False)
class HoverData:
    """What one rendered hover gives the estimator, and its truth.

    Attributes
    ----------
    inclination_deg : nominal platform inclination, deg.
    frames : detections per frame (laser unknown) with the true attitude R.
    rig : the rig the frames were rendered with.
    h_v : true altitude, mean over the frames, m.
    p3_v : (3,) true downward platform normal.
    positions : (m, 3) true camera positions, m (for the figure).
    recall : share of visible true dots detected within 3 px.
    """

    inclination_deg: float
    frames: list[MeasurementFrame]
    rig: Rig
    h_v: float
    p3_v: np.ndarray
    positions: np.ndarray
    recall: float


def load_hover(folder: str | Path, inclination_deg: float, method: str = "threshold"
               ) -> HoverData:
    """Detect the dots of one rendered hover folder and read its truth."""
    import json

    from algorithms.detection import default_params
    from algorithms.io import read_rig
    from sim.detection_io import detect_folder, measurement
    from sim.gate import match_dots, read_truth

    folder = Path(folder)
    truth = read_truth(folder)
    frames, got, vis = [], 0, 0
    for i, (rec, det) in enumerate(detect_folder(folder, method, default_params(method))):
        frames.append(measurement(rec, det))
        g, _ = match_dots(det.uv, truth.visible_uv[i], 3.0)
        got, vis = got + g, vis + len(truth.visible_uv[i])
    pos = np.array([json.loads(x)["position"] for x in
                    (folder / "labels.jsonl").read_text().splitlines() if x.strip()])
    return HoverData(inclination_deg, frames, read_rig(folder / "rig.json"), truth.h_v,
                     truth.p3_v, pos, got / vis if vis else 0.0)


@dataclass(frozen=True)
class Errors:
    """e_h = h_v - h_est (m), |e_h| / h_v (percent), e_p (deg); NaN when no answer."""

    e_h_m: float
    e_h_pct: float
    e_p_deg: float
    h_est: float
    p3_est: tuple[float, float, float]


def errors_of(data: HoverData, rig: Rig, R: np.ndarray | None = None) -> Errors:
    """Estimate with ``rig`` (and recorded attitudes ``R`` (m, 3, 3), default the true ones)."""
    from dataclasses import replace

    from algorithms.errors import NoAnswer
    from algorithms.estimation import estimate

    frames = data.frames if R is None else [replace(f, R=Rk) for f, Rk in zip(data.frames, R)]
    try:
        est = estimate(frames, rig)
    except NoAnswer:
        nan = float("nan")
        return Errors(nan, nan, nan, nan, (nan, nan, nan))
    e_h = data.h_v - est.h
    e_p = math.degrees(math.acos(float(np.clip(data.p3_v @ est.p3, -1.0, 1.0))))
    return Errors(float(e_h), float(100 * abs(e_h) / data.h_v), e_p, float(est.h),
                  tuple(float(v) for v in est.p3))


@dataclass(frozen=True, eq=False)
class HoverResult:
    """Both cases for one inclination.

    Attributes
    ----------
    data : the hover.
    perfect : case (a).
    trials : case (b), one :class:`Errors` per Monte Carlo trial.
    """

    data: HoverData
    perfect: Errors
    trials: tuple[Errors, ...]

    def trial_array(self, name: str) -> np.ndarray:
        return np.array([getattr(t, name) for t in self.trials])


def run_experiment(hovers: Sequence[HoverData], config: HoverConfig = HoverConfig()
                   ) -> list[HoverResult]:
    """Cases (a) and (b) on rendered hovers (module docstring).

    Each trial draws one calibration error and one misalignment, shared by the three hovers
    (one campaign), and fresh per-frame attitude noise per hover.
    """
    rig = hovers[0].rig
    if any(not (np.array_equal(h.rig.r, rig.r) and np.array_equal(h.rig.l, rig.l))
           for h in hovers):
        raise ValueError("the hovers were rendered with different rigs")
    rng = np.random.default_rng(config.error_seed)
    perfect = [errors_of(h, h.rig) for h in hovers]
    trials: list[list[Errors]] = [[] for _ in hovers]
    attitudes = [np.array([f.R for f in h.frames]) for h in hovers]
    for _ in range(config.trials):
        rig_hat = perturb_rig(rig, config.errors, rng)
        b = draw_misalignment(config.errors, rng)  # one campaign: same b in every hover
        for i, h in enumerate(hovers):
            R_hat = perturb_attitudes(attitudes[i], b, config.errors, rng)
            trials[i].append(errors_of(h, rig_hat, R_hat))
    return [HoverResult(h, p, tuple(t)) for h, p, t in zip(hovers, perfect, trials)]


# --------------------------------------------------------------------------- summaries
@dataclass(frozen=True)
class Summary:
    """Case (b) worst case over the inclinations, per trial, against the paper's numbers.

    ``*_q`` hold the (median, 95th percentile, maximum) over trials; ``within_paper`` the share
    of trials whose worst |e_h| % and worst e_p both stay within the paper's worst case;
    ``no_answer`` the share of (trial, hover) estimates that gave none.
    """

    worst_e_h_m_q: tuple[float, float, float]
    worst_e_h_pct_q: tuple[float, float, float]
    worst_e_p_deg_q: tuple[float, float, float]
    within_paper: float
    no_answer: float


def summarize(results: Sequence[HoverResult]) -> Summary:
    e_h = np.array([np.abs(r.trial_array("e_h_m")) for r in results])  # (inclinations, trials)
    pct = np.array([r.trial_array("e_h_pct") for r in results])
    e_p = np.array([r.trial_array("e_p_deg") for r in results])
    no_answer = float(np.mean(np.isnan(e_p)))
    worst = [np.nanmax(a, axis=0) for a in (e_h, pct, e_p)]
    q = [tuple(float(v) for v in np.nanpercentile(w, [50, 95, 100])) for w in worst]
    within = float(np.mean((worst[1] <= PAPER_MAX_E_H_PCT) & (worst[2] <= PAPER_MAX_E_P_DEG)))
    return Summary(q[0], q[1], q[2], within, no_answer)


def table(results: Sequence[HoverResult]) -> str:
    """Markdown table: per inclination, case (a) and case (b) quantiles, and the paper's row."""
    head = ("| inclination | h_v (m) | recall | (a) e_h (cm) | (a) e_h (%) | (a) e_p (deg) | "
            "(b) abs e_h cm: median / 95 % / max | (b) e_p deg: median / 95 % / max |")
    rows = [head, "|" + "---|" * 8]
    for r in results:
        a = r.perfect
        eh = np.abs(r.trial_array("e_h_m")) * 100
        ep = r.trial_array("e_p_deg")
        qh = np.nanpercentile(eh, [50, 95, 100])
        qp = np.nanpercentile(ep, [50, 95, 100])
        rows.append(f"| {r.data.inclination_deg:.0f} deg | {r.data.h_v:.3f} | "
                    f"{r.data.recall:.3f} | {a.e_h_m * 100:+.3f} | {a.e_h_pct:.3f} | "
                    f"{a.e_p_deg:.3f} | {qh[0]:.2f} / {qh[1]:.2f} / {qh[2]:.2f} | "
                    f"{qp[0]:.2f} / {qp[1]:.2f} / {qp[2]:.2f} |")
    s = summarize(results)
    rows.append(f"| worst of the {len(results)} | | | "
                f"{max(abs(r.perfect.e_h_m) for r in results) * 100:.3f} | "
                f"{max(r.perfect.e_h_pct for r in results):.3f} | "
                f"{max(r.perfect.e_p_deg for r in results):.3f} | "
                f"{s.worst_e_h_m_q[0] * 100:.2f} / {s.worst_e_h_m_q[1] * 100:.2f} / "
                f"{s.worst_e_h_m_q[2] * 100:.2f} | {s.worst_e_p_deg_q[0]:.2f} / "
                f"{s.worst_e_p_deg_q[1]:.2f} / {s.worst_e_p_deg_q[2]:.2f} |")
    rows.append(f"| paper (Sec. V.B), worst | | | {PAPER_MAX_E_H_M * 100:.1f} | "
                f"{PAPER_MAX_E_H_PCT} | {PAPER_MAX_E_P_DEG} | | |")
    return "\n".join(rows)


# --------------------------------------------------------------------------- Fig. 5
def plane_patch(p3: np.ndarray, point: np.ndarray, half: float, n: int = 2
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, n) X, Y, Z grids of the plane {x: p3 . (x - point) = 0} over a square of half-width
    ``half`` (m) in e1, e2 around ``point`` (3,)."""
    g = np.linspace(-half, half, n)
    X, Y = np.meshgrid(point[0] + g, point[1] + g)
    Z = point[2] - (p3[0] * (X - point[0]) + p3[1] * (Y - point[1])) / p3[2]
    return X, Y, Z


def figure(results: Sequence[HoverResult], path: str | Path, trial: int = 0) -> None:
    """A Fig. 5-like picture: per inclination, the vehicle, its laser beams, the true plane
    (dark) and the estimated planes of case (a) and of one case-(b) trial (light), in 3-D, with
    the errors in each title. Axes: e1, e2 and altitude (-e3) in m."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5.0 * len(results), 5.4))
    for i, r in enumerate(results):
        ax = fig.add_subplot(1, len(results), i + 1, projection="3d")
        d = r.data
        Q = d.positions.mean(axis=0)
        R0 = d.frames[0].R
        x_l = Q + d.h_v * np.array([0, 0, 1.0])
        up = lambda P: (P[..., 0], P[..., 1], -P[..., 2])  # noqa: E731  plot altitude upward
        X, Y, Z = plane_patch(d.p3_v, x_l, 0.45)
        ax.plot_surface(*up(np.stack([X, Y, Z], -1)), color="0.35", alpha=0.8, linewidth=0)
        for err, color, label in ((r.perfect, "0.75", "(a)"),
                                  (r.trials[trial] if r.trials else None, "tab:orange", "(b)")):
            if err is None or not math.isfinite(err.h_est):
                continue
            p3e = np.array(err.p3_est)
            X, Y, Z = plane_patch(p3e, Q + err.h_est * np.array([0, 0, 1.0]), 0.45)
            ax.plot_surface(*up(np.stack([X, Y, Z], -1)), color=color, alpha=0.45, linewidth=0)
        # the vehicle: arms along b1 +- b2 (0.2 m), and the beams to the true plane
        arms = np.array([[0.2, 0.2, 0], [-0.2, -0.2, 0], [0.2, -0.2, 0], [-0.2, 0.2, 0]])
        A = Q + arms @ R0.T
        for a, b in ((0, 1), (2, 3)):
            ax.plot(*up(np.stack([A[a], A[b]])), color="k", lw=2)
        L0 = Q + d.rig.r @ R0.T
        dirs = d.rig.l @ R0.T
        s = ((x_l - L0) @ d.p3_v) / (dirs @ d.p3_v)
        P = L0 + s[:, None] * dirs
        for j in range(d.rig.n):
            ax.plot(*up(np.stack([L0[j], P[j]])), color="tab:red", lw=0.8)
        ax.scatter(*up(P), color="tab:red", s=6)
        a_, b_ = r.perfect, r.trials[trial] if r.trials else None
        title = (f"{d.inclination_deg:.0f} deg: h_v = {d.h_v:.3f} m\n(a) e_h {a_.e_h_m * 100:+.2f} cm,"
                 f" e_p {a_.e_p_deg:.2f} deg")
        if b_ is not None and math.isfinite(b_.e_p_deg):
            title += f"\n(b) e_h {b_.e_h_m * 100:+.2f} cm, e_p {b_.e_p_deg:.2f} deg"
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("e1 (m)")
        ax.set_ylabel("e2 (m)")
        ax.set_zlabel("altitude -e3 (m)")
        ax.view_init(elev=14, azim=-60)
        ax.set_box_aspect((1, 1, 0.9))
    fig.suptitle("Hover over the inclined platform (paper Fig. 5): true plane dark, estimate "
                 "with perfect calibration light gray (a), with mocap-sized errors orange (b)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""Matching detections to true dots: the one rule every score (sweep, gate, hover) counts with."""
from __future__ import annotations

import numpy as np

__all__ = ["match_dots"]


def match_dots(uv_det: np.ndarray, uv_true: np.ndarray, radius_px: float,
               visible: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One-to-one matching of detections to visible true dots within ``radius_px``.

    The assignment of minimum total distance among pairs closer than ``radius_px``
    (``scipy.optimize.linear_sum_assignment``). A true dot with a match is *recovered*; a
    detection with none is *spurious* (``len(uv_det) - len(det_idx)``).

    Parameters
    ----------
    uv_det : (k, 2) detections, px.
    uv_true : (n, 2) true dots, px.
    radius_px : largest accepted distance, px.
    visible : (n,) bool, the true dots that can be matched (default: all).

    Returns
    -------
    det_idx, true_idx : (q,) int indices of matched pairs.
    dist : (q,) their distances, px.
    """
    from scipy.optimize import linear_sum_assignment

    uv_det = np.asarray(uv_det, float).reshape(-1, 2)
    uv_true = np.asarray(uv_true, float).reshape(-1, 2)
    vis = np.flatnonzero(np.ones(len(uv_true), bool) if visible is None else visible)
    if len(uv_det) == 0 or vis.size == 0:
        e = np.zeros(0, dtype=int)
        return e, e, np.zeros(0)
    d = np.linalg.norm(uv_det[:, None, :] - uv_true[vis][None, :, :], axis=2)
    # only detections near some true dot can match; the rest are spurious (keeps a flooded
    # frame's thousands of blobs out of the assignment)
    near = np.flatnonzero(d.min(axis=1) <= radius_px)
    if near.size == 0:
        e = np.zeros(0, dtype=int)
        return e, e, np.zeros(0)
    dn = d[near]
    cost = np.where(dn <= radius_px, dn, 1e6)
    ri, ci = linear_sum_assignment(cost)
    ok = cost[ri, ci] <= radius_px
    return near[ri[ok]], vis[ci[ok]], dn[ri[ok], ci[ok]]

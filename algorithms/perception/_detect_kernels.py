"""Compiled loops of the detectors (numba): tile maxima, windows, contour and blob sums;
re-exported here from their homes in :mod:`.kernels` (detection_tiles, detection_background,
detection_difference, registration).

:mod:`laserbench.algorithms.perception.detection` is the only user. Each kernel is one pass over the
pixels it needs, where numpy and OpenCV would make one call (and one pass) per statistic. The
results are those of the whole-frame OpenCV / numpy code they replace (tests/test_detection_fast.py
compares with that code's dots, kept in tests/data/golden): every sum
here is of integers (pixel coordinates and integer signals), so it is exact in any order.

All kernels are two-tier dispatchers (:mod:`laserbench.algorithms.core.jit`, ``cache=True,
nogil=True``): they run as Python until compiling pays (a frame of 4 M pixels or more is
compiled at once), then are compiled once per machine (the cache lives next to their modules),
and compiled code is free of the GIL so that detector threads overlap.
"""
from __future__ import annotations

from .kernels.detection_background import (background_fill, background_rows, background_stats,
                                           cell_means, cell_means_pair, count_at_most,
                                           frame_median, median_of_counts, robust_sigma_of_counts)
from .kernels.detection_difference import (SHIFT_STEPS, difference_fill, difference_stats,
                                           shift_frame)
from .kernels.detection_tiles import (band_max, blob_sums, blob_table, contour_stats,
                                      flags_from_bands, merge_boxes, threshold_mosaic, tile_flags,
                                      tile_windows)
from .kernels.registration import (correlation_peak, cross_power, gaussian_blur, halved_mean_free,
                                   phase_pack, refine_shift, registration_levels)

__all__ = ["band_max", "tile_flags", "merge_boxes", "tile_windows", "threshold_mosaic",
           "contour_stats", "blob_sums", "cell_means", "background_rows", "background_stats",
           "background_fill", "flags_from_bands", "difference_stats", "difference_fill",
           "median_of_counts", "robust_sigma_of_counts", "blob_table", "gaussian_blur",
           "refine_shift", "shift_frame", "phase_pack", "cross_power", "correlation_peak",
           "count_at_most", "registration_levels", "cell_means_pair", "frame_median",
           "halved_mean_free", "SHIFT_STEPS"]

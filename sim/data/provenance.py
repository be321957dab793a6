"""Provenance of an output: the versions of the code that decided its bytes.

Every manifest (render, dataset, sweep, mission, campaign) records :func:`versions` under
``"versions"``; ``dataset.code_digest`` adds the hash of laserbench's own code.
"""
from __future__ import annotations

import sys
from functools import lru_cache
from importlib import metadata

__all__ = ["DISTRIBUTIONS", "versions"]

#: Distributions whose code decides the bytes of a render, a dataset, a sweep or a plot.
DISTRIBUTIONS = ("laserbench", "mitsuba", "drjit", "numpy", "scipy", "opencv-python-headless",
                 "trimesh", "OpenEXR", "matplotlib", "numba", "zlib-ng")


def versions() -> dict[str, str]:
    """Python's version and each of :data:`DISTRIBUTIONS`' (``"absent"`` when not installed),
    read from the installed metadata (nothing is imported); a new dict each call."""
    return dict(_versions())


@lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str], ...]:
    """:func:`versions`, read once per process (the metadata's parse took about 25 ms, paid by
    every manifest: a dataset worker writes one per sequence)."""
    out = [("python", ".".join(map(str, sys.version_info[:3])))]
    for dist in DISTRIBUTIONS:
        try:
            out.append((dist, metadata.version(dist)))
        except metadata.PackageNotFoundError:
            out.append((dist, "absent"))
    return tuple(out)

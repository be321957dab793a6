"""Manifests' ``versions``: every distribution whose code decides an output's bytes."""
from __future__ import annotations

from importlib import metadata

from laserbench.sim.data.provenance import DISTRIBUTIONS, versions


def test_versions_name_the_installed_distributions_and_are_a_fresh_dict():
    v = versions()
    assert set(v) == {"python", *DISTRIBUTIONS}
    # the compiled sensor samplers and the PNG encoder decide bytes too
    assert {"numba", "zlib-ng", "mitsuba", "drjit", "numpy"} <= set(v)
    assert v["zlib-ng"] == metadata.version("zlib-ng") and v["numba"] == metadata.version("numba")
    v["numpy"] = "changed"  # a caller's edit does not reach the next manifest
    assert versions()["numpy"] == metadata.version("numpy")

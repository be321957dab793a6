"""Dataset workers: the per-process caches of the scene build and the thread shares leave the
bytes as they were (same seed => same bytes for any worker count, thread count, warm or cold)."""
from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from laserbench.sim.data.dataset import WORKER_PRELOAD, build_dataset, load_spec, warm_up
from laserbench.sim.data.executors import LocalExecutor
from laserbench.sim.scene.textures import make_texture

from _dataset_helpers import reference_dataset, tree_digest, write_spec


def test_texture_cache_gives_the_generated_map_read_only():
    tex = make_texture("plywood", 3, resolution=64)
    assert make_texture("plywood", 3, resolution=64) is tex  # generated once per process
    fresh = make_texture.__wrapped__("plywood", 3, resolution=64)  # the generator itself
    np.testing.assert_array_equal(tex.a, fresh.a)
    assert fresh.a.dtype == np.float32
    with pytest.raises(ValueError, match="read-only"):
        tex.a[0, 0] = 0.0  # no caller can change the map the others share


def test_laser_profile_cache_gives_the_computed_profile_read_only():
    from laserbench.sim.render.scene_dict import laser_profile

    tex, cutoff, solid = laser_profile(0.6e-3, 1.5)
    assert laser_profile(0.6e-3, 1.5)[0] is tex
    tex0, cutoff0, solid0 = laser_profile.__wrapped__(0.6e-3, 1.5)
    np.testing.assert_array_equal(tex, tex0)
    assert (cutoff, solid) == (cutoff0, solid0)
    with pytest.raises(ValueError, match="read-only"):
        tex[0, 0] = 1.0


def test_surface_and_prefilter_caches_give_the_computed_maps_read_only():
    """Scenes on one surface share its map, its prefiltered maps and their bitmaps (a dataset
    worker's sequences differ in inclination, not in blur), equal to the uncached ones."""
    from laserbench.sim.scene.textures import prefilter, prefiltered, surface_texture

    tex = surface_texture("concrete", 4, "", 1.5)
    assert surface_texture("concrete", 4, "", 1.5) is tex
    np.testing.assert_array_equal(tex.a, surface_texture.__wrapped__("concrete", 4, "", 1.5).a)
    blurred = prefiltered(tex, 1.7)
    assert prefiltered(tex, 1.7) is blurred
    np.testing.assert_array_equal(blurred, prefilter(tex.a, 1.7))
    assert not np.array_equal(blurred, tex.a)  # the blur did something
    with pytest.raises(ValueError, match="read-only"):
        blurred[0, 0] = 0.0
    tinted = surface_texture("concrete", 4, "grass", 1.5)  # another reflectance: its own map
    assert tinted is surface_texture("concrete", 4, "grass", 1.5) and tinted is not tex
    with pytest.raises(ValueError, match="read-only"):
        tinted.a[0, 0] = 0.0


@pytest.mark.render
def test_albedo_bitmap_cache_gives_the_computed_bitmap():
    from laserbench.sim.render.backend import albedo_bitmap
    from laserbench.sim.scene.textures import prefiltered, surface_texture

    tex = surface_texture("plywood", 2, "", 1.0)
    k = (0.25, 0.5, 0.75)
    bmp = albedo_bitmap(tex, 1.3, k)
    assert albedo_bitmap(tex, 1.3, k) is bmp
    want = prefiltered(tex, 1.3)[..., None] * np.asarray(k, np.float32)
    np.testing.assert_array_equal(np.array(bmp), want)


@pytest.mark.render
@pytest.mark.long
def test_one_thread_and_a_warm_pool_give_the_reference_bytes(tmp_path_factory, tmp_path):
    """The reference: one worker with all cores. Here one worker with one thread, and a kept
    pool of two warmed workers whose shares grow at the tail (3 sequences on 2 workers)."""
    ref = tree_digest(reference_dataset(tmp_path_factory))
    spec = load_spec(write_spec(tmp_path))
    build_dataset(spec, tmp_path / "one-thread", executor=LocalExecutor(1, threads=1))
    assert tree_digest(tmp_path / "one-thread") == ref
    with LocalExecutor(2, preload=WORKER_PRELOAD) as ex:
        ex.start(partial(warm_up, spec))
        build_dataset(spec, tmp_path / "pool", executor=ex)
    assert tree_digest(tmp_path / "pool") == ref

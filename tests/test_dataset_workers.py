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

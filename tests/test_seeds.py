"""Seed derivation (sim/seeds.py): one home, salts fixed, streams of different kinds apart."""
import hashlib

import numpy as np

from laserbench.sim import seeds


def test_derived_seeds_are_the_seedsequence_words_of_base_and_keys():
    # independent closed form: numpy's SeedSequence of the entropy list, first uint32 word
    for base, keys in ((0, ()), (7, (seeds.MISSION_SPEC_DRAWS,)), (2**40, (3, 1, 0))):
        want = int(np.random.SeedSequence([base, *keys]).generate_state(1)[0])
        assert seeds.derive_seed(base, *keys) == want


def test_salts_are_the_values_the_outputs_were_written_with():
    # Changing a salt changes every file derived from it (same seed => same bytes).
    assert (seeds.MISSION_SPEC_DRAWS, seeds.MISSION_RUN_STREAMS, seeds.DATASET_RANDOM_DRAWS) == (
        0x5EED, 0x4D15, 0x5EED0F0A)
    assert (seeds.SEQUENCE_POSES, seeds.SEQUENCE_EXPOSURES) == (0, 1)
    assert (seeds.SKY_SAMPLER, seeds.SUN_SAMPLER, seeds.SECOND_CROP_BATCH) == (
        0x632BE5AB, 0x9E3779B9, 1)
    kinds = [seeds.MISSION_SPEC_DRAWS, seeds.MISSION_RUN_STREAMS, seeds.DATASET_RANDOM_DRAWS]
    assert len({seeds.derive_seed(1, k) for k in kinds}) == len(kinds)


def test_digest_seed_is_sha256_of_the_canonical_json():
    blob = b'["poses", 3, {"a": 1, "b": "x"}]'
    want = int.from_bytes(hashlib.sha256(blob).digest()[:4], "little")
    assert seeds.digest_seed("poses", 3, {"b": "x", "a": 1}) == want


def test_offset_seed_wraps_at_32_bits():
    assert seeds.offset_seed(2**32 - 1, 1) == 0
    assert seeds.offset_seed(5, seeds.SKY_SAMPLER) == 5 + 0x632BE5AB

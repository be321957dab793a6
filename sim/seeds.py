"""Seed derivation: every random stream of the simulator comes from its user-given seed here.

Same seed => same bytes rests on this module alone. A stream is named by the user's seed and
integer keys; a key that names a *kind* of stream (rather than an index such as a frame or a
mission number) is one of the salts below, so two kinds of stream drawn from one user seed never
share their numbers. The salts' values are part of the output format: changing one changes every
file derived from it.

- :func:`seed_sequence` / :func:`derive_seed`: a :class:`numpy.random.SeedSequence` of
  ``(base, *keys)`` (its first 32-bit word for :func:`derive_seed`).
- :func:`digest_seed`: a seed from structured keys (strings, dicts of scene parameters): the first
  four bytes of the SHA-256 of their canonical JSON.
- :func:`offset_seed`: ``base + salt`` modulo 2^32, for Mitsuba samplers (which take a uint32)
  that must differ between the passes of one exposure.
"""
from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

__all__ = ["MISSION_SPEC_DRAWS", "MISSION_RUN_STREAMS", "DATASET_RANDOM_DRAWS", "SEQUENCE_POSES",
           "SEQUENCE_EXPOSURES", "SKY_SAMPLER", "SUN_SAMPLER", "SECOND_CROP_BATCH",
           "FIXED_PATTERN", "SPECKLE", "LASER_POWERS", "HOVER_CALIBRATION", "BAKE_SKY", "seed_sequence", "derive_seed",
           "digest_seed", "offset_seed"]

#: Salt of the draws of a closed-loop mission's spec (inclination, azimuth, platform, disturbance).
MISSION_SPEC_DRAWS = 0x5EED
#: Salt of a closed-loop mission's run streams (gusts, control noise, pose, sensor, render).
MISSION_RUN_STREAMS = 0x4D15
#: Salt of a dataset spec's ``[random]`` parameter draws.
DATASET_RANDOM_DRAWS = 0x5EED_0F_0A
#: Key of a rendered sequence's hover poses (``render_sequence``).
SEQUENCE_POSES = 0
#: Key of a rendered sequence's per-exposure streams (sampler seed, sensor noise).
SEQUENCE_EXPOSURES = 1
#: Offset of the Mitsuba sampler of the sky pass from the exposure's seed.
SKY_SAMPLER = 0x632BE5AB
#: Offset of the Mitsuba sampler of the sun pass from the exposure's seed.
SUN_SAMPLER = 0x9E3779B9
#: Offset of the Mitsuba sampler of the second batch of laser crops.
SECOND_CROP_BATCH = 1
#: Key of the sensor's fixed-pattern noise (seed_sequence(fpn_seed, FIXED_PATTERN)).
FIXED_PATTERN = 0xF1ED
#: Key of an exposure's laser speckle pattern (seed_sequence(exposure seed, SPECKLE)).
SPECKLE = 0x5BEC
#: Key of the per-laser power draws (seed_sequence(power_seed, LASER_POWERS)).
LASER_POWERS = 0x9A5E
#: Offset of the hover experiment's calibration dataset seed from its hover seed.
HOVER_CALIBRATION = 1
#: Key of the ambient bake's sky-lattice shifts (seed_sequence(0, BAKE_SKY): one bake per scene).
BAKE_SKY = 0xBA4E


def seed_sequence(base: int, *keys: int) -> np.random.SeedSequence:
    """The :class:`numpy.random.SeedSequence` of the entropy ``(base, *keys)`` (integers >= 0)."""
    return np.random.SeedSequence([int(base), *(int(k) for k in keys)])


def derive_seed(base: int, *keys: int) -> int:
    """A uint32 seed of ``(base, *keys)``: the first word of :func:`seed_sequence`'s state."""
    return int(seed_sequence(base, *keys).generate_state(1)[0])


def digest_seed(*parts: Any) -> int:
    """A uint32 seed of structured keys: SHA-256 of ``json.dumps(parts, sort_keys=True)``, first
    four bytes, little-endian (objects JSON cannot write are written by ``str``)."""
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return int.from_bytes(hashlib.sha256(blob).digest()[:4], "little")


def offset_seed(base: int, salt: int) -> int:
    """``(base + salt) mod 2^32``: a Mitsuba sampler seed apart from ``base``'s by ``salt``."""
    return (int(base) + int(salt)) & 0xFFFFFFFF

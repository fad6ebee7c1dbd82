"""Per-(mission, step, stream) seeds: every random draw of a mission comes from one integer seed.

``step_seed(mission_seed, step, stream)`` mixes the three through numpy's ``SeedSequence`` so
that streams (planning, sensing, belief, target) are independent and a step's draws do not
depend on how many draws earlier steps made. Seeds fit in a signed 64-bit integer (numba).
The hash is computed by ``planner._seeding_kernels`` (numpy's algorithm, compiled; equal to
``SeedSequence`` bit for bit, about 4 times faster).
"""

from __future__ import annotations

import zlib

import numpy as np

from planner._seeding_kernels import seed_sequence_u64
from planner.errors import PlannerConfigError

# Named streams; any other string is hashed (crc32), any non-negative int is used as is.
STREAMS: dict[str, int] = {"plan": 1, "observe": 2, "belief": 3, "target": 4, "policy": 5}

_MASK63 = (1 << 63) - 1
_M32 = 0xFFFFFFFF


def _entropy_words(values: tuple[int, ...]) -> np.ndarray:
    """numpy's entropy coercion of a list of non-negative ints: each as little-endian 32-bit words, 0 as [0]."""
    words: list[int] = []
    for n in values:
        if n == 0:
            words.append(0)
        while n:
            words.append(n & _M32)
            n >>= 32
    return np.array(words, dtype=np.uint32)


def stream_id(stream: str | int) -> int:
    """The integer of a named stream (or of an integer stream, unchanged)."""
    if isinstance(stream, bool):
        raise PlannerConfigError(f"stream: must be a name or a non-negative int, got {stream!r}")
    if isinstance(stream, int):
        if stream < 0:
            raise PlannerConfigError(f"stream: must be >= 0, got {stream}")
        return stream
    if isinstance(stream, str) and stream:
        return STREAMS.get(stream, (zlib.crc32(stream.encode()) | (1 << 32)))
    raise PlannerConfigError(f"stream: must be a name or a non-negative int, got {stream!r}")


def step_seed(mission_seed: int, step: int, stream: str | int = "plan") -> int:
    """A seed in [0, 2**63) for one (mission, step, stream); the same inputs give the same seed."""
    for name, v in (("mission_seed", mission_seed), ("step", step)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or int(v) < 0:
            raise PlannerConfigError(f"{name}: must be a non-negative integer, got {v!r}")
    words = _entropy_words((int(mission_seed), int(step), stream_id(stream)))
    return int(seed_sequence_u64(words)) & _MASK63


def rng_for(mission_seed: int, step: int, stream: str | int) -> np.random.Generator:
    """A numpy Generator seeded by :func:`step_seed`."""
    return np.random.default_rng(step_seed(mission_seed, step, stream))

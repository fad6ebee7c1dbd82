"""Compiled SeedSequence hash of ``planner.seeding`` (numba, ``cache=True``). Private.

The algorithm is numpy's ``SeedSequence`` (Melissa O'Neill's randutils ``seed_seq_fe``: a pool
of four 32-bit words, hashmix and mix), entropy only, no spawn key, one 64-bit word of output.
numpy's takes about 12 microseconds a call (its Python-level object set-up), this one about 3
(``missionlog bench``: ``seed_hash_us``, ``seed_hash_speedup_vs_numpy``); three calls a step were
a large part of a baseline's episode. Equality with numpy is tested on many random inputs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_M32 = np.uint64(0xFFFFFFFF)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_L = np.uint64(0xCA01F9DD)
_MIX_R = np.uint64(0x4973F715)
_S16 = np.uint64(16)
_S32 = np.uint64(32)
_POOL = 4


@njit(cache=True)
def _hashmix(value: np.uint64, h: np.ndarray) -> np.uint64:
    """hashmix of seed_seq_fe on 32-bit words held in uint64 (the hash constant lives in h[0])."""
    value = value ^ h[0]
    h[0] = (h[0] * _MULT_A) & _M32
    value = (value * h[0]) & _M32
    return value ^ (value >> _S16)


@njit(cache=True)
def _mix(x: np.uint64, y: np.uint64) -> np.uint64:
    """mix of seed_seq_fe: (L x - R y) mod 2**32, xorshifted."""
    result = ((_MIX_L * x) - (_MIX_R * y)) & _M32
    return result ^ (result >> _S16)


@njit(cache=True)
def seed_sequence_u64(entropy: np.ndarray) -> np.uint64:
    """``SeedSequence(entropy words).generate_state(1, uint64)[0]`` for uint32 entropy words."""
    h = np.empty(1, dtype=np.uint64)
    h[0] = _INIT_A
    pool = np.zeros(_POOL, dtype=np.uint64)
    n = entropy.shape[0]
    for i in range(_POOL):
        pool[i] = _hashmix(np.uint64(entropy[i]) if i < n else np.uint64(0), h)
    for i_src in range(_POOL):
        for i_dst in range(_POOL):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], _hashmix(pool[i_src], h))
    for i_src in range(_POOL, n):
        for i_dst in range(_POOL):
            pool[i_dst] = _mix(pool[i_dst], _hashmix(np.uint64(entropy[i_src]), h))
    hb = _INIT_B
    out = np.uint64(0)
    for i in range(2):
        v = pool[i] ^ hb
        hb = (hb * _MULT_B) & _M32
        v = (v * hb) & _M32
        out |= (v ^ (v >> _S16)) << (_S32 * np.uint64(i))
    return out

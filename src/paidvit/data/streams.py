"""The independent random streams of one sample: the children of ``SeedSequence(entropy)``.

A sample's randomness comes from ``numpy.random.SeedSequence([seed, epoch, index])``,
split by ``spawn`` into one stream per use (geometry, FPM partner, each view), each a
``PCG64`` generator. NumPy builds every child from scratch — hashing the shared entropy
again, then a new bit generator — about 20 µs a stream, a tenth of a G3 sample's worker
time. :class:`SampleStreams` gives the very same generators (tested bit for bit against
NumPy): the entropy's hash, which all children share, is computed once per sample, each
child adds its spawn key, and a generator kept per stream slot in this thread is
re-seeded with the resulting ``PCG64`` state (NumPy's ``SeedSequence`` mixing and
``PCG64`` seeding, in Python integers). Entropy words ≥ 2³² take NumPy's own path.

A generator returned for slot k is valid until slot k is asked for again in the same
thread (the next sample's): use it within the sample, do not keep it.
"""

from __future__ import annotations

import threading

import numpy as np

_M32, _M128 = 0xFFFFFFFF, (1 << 128) - 1
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645
_POOL_SIZE = 4
_slots = threading.local()


class _Hash:
    """NumPy's ``hashmix`` with its evolving constant."""

    def __init__(self, const: int = _INIT_A) -> None:
        self.const = const

    def __call__(self, value: int) -> int:
        value ^= self.const
        self.const = (self.const * _MULT_A) & _M32
        value = (value * self.const) & _M32
        return value ^ (value >> 16)


def _mix(x: int, y: int) -> int:
    r = (_MIX_L * x - _MIX_R * y) & _M32
    return r ^ (r >> 16)


def _pcg64_state(pool: list[int]) -> dict:
    """``PCG64(seed_seq).state`` of a sequence whose entropy pool is ``pool``: its
    ``generate_state(4, uint64)`` as the 128-bit seed and increment, then PCG's
    ``srandom``: two steps around adding the seed."""
    const, words = _INIT_B, []
    for i in range(8):
        value = pool[i % _POOL_SIZE] ^ const
        const = (const * _MULT_B) & _M32
        value = (value * const) & _M32
        words.append(value ^ (value >> 16))
    u64 = [words[2 * i] | (words[2 * i + 1] << 32) for i in range(4)]
    seed, inc = (u64[0] << 64) | u64[1], ((((u64[2] << 64) | u64[3]) << 1) | 1) & _M128
    state = (((inc + seed) & _M128) * _PCG_MULT + inc) & _M128
    return {"bit_generator": "PCG64", "state": {"state": state, "inc": inc},
            "has_uint32": 0, "uinteger": 0}  # fmt: skip


class SampleStreams:
    """``streams(k)`` = ``default_rng(SeedSequence(entropy, spawn_key=(k,)))``, what
    ``SeedSequence(entropy).spawn(n)[k]`` seeds (see the module docstring)."""

    def __init__(self, entropy: tuple[int, ...]) -> None:
        self.entropy = entropy
        self._pool: list[int] | None = None
        if len(entropy) <= _POOL_SIZE and all(0 <= v <= _M32 for v in entropy):
            words = [*entropy, *[0] * (_POOL_SIZE - len(entropy))]  # padded: a spawn key follows
            hash_ = _Hash()
            pool = [hash_(w) for w in words]
            for src in range(_POOL_SIZE):
                for dst in range(_POOL_SIZE):
                    if src != dst:
                        pool[dst] = _mix(pool[dst], hash_(pool[src]))
            self._pool, self._const = pool, hash_.const

    def __call__(self, k: int) -> np.random.Generator:
        if self._pool is None:
            return np.random.default_rng(np.random.SeedSequence(list(self.entropy), spawn_key=(k,)))
        hash_ = _Hash(self._const)
        pool = [_mix(p, hash_(k)) for p in self._pool]  # the spawn key, past the pool
        slots = _slots.__dict__.setdefault("generators", {})
        if k not in slots:
            slots[k] = np.random.Generator(np.random.PCG64())
        slots[k].bit_generator.state = _pcg64_state(pool)
        return slots[k]

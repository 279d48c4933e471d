"""A sample's random streams are NumPy's SeedSequence children, bit for bit."""

from __future__ import annotations

import numpy as np

from paidvit.data.streams import SampleStreams


def test_streams_are_the_seed_sequence_children() -> None:
    rng = np.random.default_rng(0)
    cases = [
        (0, 0, 0),
        (2**32 - 1, 7, 0),
        (2**32, 1, 2),
        (5, 2**40, 3),
    ]  # the last two: numpy's path
    cases += [
        tuple(int(v) for v in rng.integers(0, hi, 3)) for hi in (60, 2**32) for _ in range(200)
    ]
    for entropy in cases:
        streams = SampleStreams(entropy)
        children = np.random.SeedSequence(list(entropy)).spawn(5)
        for k, child in enumerate(children):
            expected = np.random.default_rng(child)
            got = streams(k)
            np.testing.assert_array_equal(got.random(4), expected.random(4))
            assert got.integers(2**63) == expected.integers(2**63)
            np.testing.assert_array_equal(got.standard_normal(3), expected.standard_normal(3))

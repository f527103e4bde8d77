"""``RandomStream`` draws exactly what numpy's ``Generator`` draws, and leaves it in the same state.

Each test runs one seeded sequence of mixed calls through a plain ``Generator`` and through a
``RandomStream`` over an equal one, and compares every value and, wherever the stream lets go of the
generator, the bit generator's whole state (PCG64's words and its buffered 32-bit half).
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from sb3_pwcq.random_stream import BLOCK, RandomStream

#: spans around the edges: a single value (numpy draws nothing), powers of two, odd spans with a high
#: rejection threshold, 2³² − 1 and 2³² (numpy's unbounded 32-bit draw), a wider one (numpy's own call)
SPANS = [1, 2, 3, 5, 6, 7, 1296, 2**31 + 7, 2**32 - 1, 2**32, 2**32 + 1, 2**40]


def mixed_calls(seed: int, n: int):
    """A seeded sequence of calls: (name, args) pairs, as the learner and a user might make them."""
    chooser = random.Random(seed)
    for _ in range(n):
        kind = chooser.random()
        if kind < 0.3:
            yield "random", ()
        elif kind < 0.75:
            yield "integers", (chooser.choice(SPANS),)
        elif kind < 0.95:
            low = chooser.randint(-5, 5)
            yield "integers", (low, low + chooser.randint(1, 9))
        elif kind < 0.98:
            yield "let_go", ()
        else:
            yield "numpy_call", ()


@pytest.mark.parametrize("seed", range(12))
def test_every_draw_and_the_state_equal_numpys(seed: int) -> None:
    numpy_generator, stream = np.random.default_rng(seed), RandomStream.seeded(seed)
    for name, args in mixed_calls(seed, 3 * BLOCK):
        if name == "let_go":
            assert stream.bit_generator.state == numpy_generator.bit_generator.state
        elif name == "numpy_call":  # a call the stream does not make itself: numpy's, on the exact state
            np.testing.assert_array_equal(stream.generator.standard_normal(3), numpy_generator.standard_normal(3))
        else:
            ours, theirs = getattr(stream, name)(*args), getattr(numpy_generator, name)(*args)
            assert ours == theirs and type(ours) in (int, float, np.int64), (name, args)
    assert stream.generator.bit_generator.state == numpy_generator.bit_generator.state


def test_a_state_set_from_outside_is_read_afresh() -> None:
    """A saved model's state is set through ``bit_generator``; the next draw starts from it, half included."""
    reference = np.random.default_rng(7)
    reference.integers(5)  # leaves a buffered 32-bit half in the state
    stream = RandomStream.seeded(0)
    stream.random()
    stream.bit_generator.state = reference.bit_generator.state
    assert [stream.integers(1000) for _ in range(5)] == [int(reference.integers(1000)) for _ in range(5)]
    assert stream.random() == reference.random()


def test_the_calls_it_does_not_make_itself_are_numpys() -> None:
    stream, reference = RandomStream.seeded(3), np.random.default_rng(3)
    np.testing.assert_array_equal(stream.integers(10, size=4), reference.integers(10, size=4))
    np.testing.assert_array_equal(stream.random(3), reference.random(3))
    assert stream.integers(np.int64(9)) == reference.integers(np.int64(9))
    with pytest.raises(ValueError, match="high <= 0"):
        stream.integers(0)
    with pytest.raises(TypeError, match="PCG64"):
        RandomStream(np.random.Generator(np.random.MT19937(0)))

"""``RandomStream``: numpy's ``Generator.random()`` and scalar ``Generator.integers()``, at a fraction of the cost.

A learner draws a few numbers per env step (the ε coin, a tie among maximal actions, a local-exploration
window per actuator), and each call of numpy's ``Generator.integers`` costs ~2.7 µs here, about as much as
the rest of the learner's step. The numbers themselves are cheap: a PCG64 output is one 64-bit word.
``RandomStream`` draws those words 256 at a time (one ``random_raw`` call) and turns them into the numbers
numpy would return, with numpy's own algorithms, so every draw, and the generator's state afterwards, is
the one ``Generator`` itself gives (``tests/test_random_stream.py`` checks mixed sequences against it):

- ``random()``: numpy's ``next_double``, ``(word >> 11) · 2⁻⁵³``;
- ``integers(low, high)`` with ``high − low < 2³² − 1``: Lemire's bounded draw on 32-bit halves, as numpy's
  ``buffered_bounded_lemire_uint32``, with PCG64's one-half buffer (``has_uint32``/``uinteger``) kept here;
  a span of one draws nothing, as in numpy.

Anything else — a ``size``, a ``dtype``, a wider span, ``bit_generator``, any other call through
``generator`` — first hands the generator back its exact state (the words not yet used are rewound with
``PCG64.advance``), then is numpy's own. The next fast draw reads the state afresh, so using the generator
directly in between is safe. Only a reference to ``bit_generator`` kept across fast draws would see a state
the stream has moved past. (There is no ``__getattr__`` forwarding the rest: on Python 3.11 a class with one
loses the specialised attribute look-ups its draws live on.)
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: 64-bit words drawn per ``random_raw`` call
BLOCK = 256
_TWO_POW_MINUS_53 = 1.0 / 9007199254740992.0
_UINT32 = 0xFFFFFFFF


class RandomStream:
    """A PCG64 ``numpy.random.Generator`` whose scalar ``random()`` and ``integers()`` are drawn in blocks.

    Draws equal the generator's own; ``integers`` returns a Python ``int`` (numpy returns an equal
    ``np.int64``). For any other call, use :attr:`generator`.

    :param generator: the generator to draw from (its bit generator must be ``PCG64``)
    """

    def __init__(self, generator: np.random.Generator) -> None:
        if not isinstance(generator.bit_generator, np.random.PCG64):
            raise TypeError(f"RandomStream needs a PCG64 generator, got {type(generator.bit_generator).__name__}.")
        self._generator = generator
        self._block: list[int] = []
        self._pos = BLOCK  # the block is used up: the next draw reads the generator's state
        self._block_start: dict[str, Any] | None = None  # the generator's state before the block (None: detached)
        self._has_half, self._half = 0, 0  # PCG64's buffered upper 32 bits, while the stream owns the state

    @classmethod
    def seeded(cls, seed: int | None) -> RandomStream:
        """``RandomStream(np.random.default_rng(seed))``."""
        return cls(np.random.default_rng(seed))

    # ------------------------------------------------------------------ the fast draws
    def _refill(self) -> bool:
        """Draw the next block; returns True when the stream just took over a generator holding a buffered
        32-bit half (the next 32-bit draw is that half)."""
        bit_generator = self._generator.bit_generator
        state = bit_generator.state
        took_half = False
        if self._block_start is None:  # taking the generator over: its buffered half becomes ours
            self._has_half, self._half = state["has_uint32"], state["uinteger"]
            took_half = bool(self._has_half)
        self._block_start = state
        self._block = bit_generator.random_raw(BLOCK).tolist()
        self._pos = 0
        return took_half

    def _next_uint32(self) -> int:
        """numpy's ``next_uint32`` for PCG64: the low half of a new word, its high half buffered."""
        if self._has_half:
            self._has_half = 0
            return self._half
        pos = self._pos
        if pos == BLOCK:
            if self._refill():
                self._has_half = 0
                return self._half
            pos = 0
        self._pos = pos + 1
        word = self._block[pos]
        self._has_half, self._half = 1, word >> 32
        return word & _UINT32

    def random(self, size: Any = None, dtype: Any = None, out: Any = None) -> Any:
        """A float in [0, 1), as ``Generator.random()``; with any argument, numpy's own call."""
        if size is not None or dtype is not None or out is not None:
            return self.generator.random(size, np.float64 if dtype is None else dtype, out)
        pos = self._pos
        if pos == BLOCK:
            self._refill()
            pos = 0
        self._pos = pos + 1
        return (self._block[pos] >> 11) * _TWO_POW_MINUS_53

    def integers(self, low: Any, high: Any = None, size: Any = None, dtype: Any = None, endpoint: bool = False) -> Any:
        """An int in [low, high) (``[0, low)`` when ``high`` is None), as ``Generator.integers``; for a span
        over 2³² − 1, or with ``size``, ``dtype`` or ``endpoint``, numpy's own call (and its errors)."""
        if high is None:
            low, high = 0, low
        if type(low) is int and type(high) is int and size is None and dtype is None and not endpoint:
            span = high - low
            if 1 < span < _UINT32:
                scaled = self._next_uint32() * span
                if (scaled & _UINT32) < span:  # rejection, to remove the bias (numpy's threshold)
                    threshold = ((1 << 32) - span) % span
                    while (scaled & _UINT32) < threshold:
                        scaled = self._next_uint32() * span
                return low + (scaled >> 32)
            if span == 1:  # numpy draws nothing for a single value
                return low
        return self.generator.integers(low, high, size, np.int64 if dtype is None else dtype, endpoint)

    # ------------------------------------------------------------------ the generator itself
    @property
    def generator(self) -> np.random.Generator:
        """The generator, in the exact state the draws so far left it (the stream lets go of it)."""
        if self._block_start is not None:
            bit_generator = self._generator.bit_generator
            bit_generator.state = self._block_start
            bit_generator.advance(self._pos)  # rewinds the words not used yet (and clears the half buffer)
            state = bit_generator.state
            state["has_uint32"], state["uinteger"] = self._has_half, self._half
            bit_generator.state = state
            self._block_start, self._pos, self._has_half = None, BLOCK, 0
        return self._generator

    @property
    def bit_generator(self) -> np.random.BitGenerator:
        return self.generator.bit_generator

"""Observation → state cell with numpy alone.

The arithmetic behind :class:`sb3_pwcq.grid.StateGrid`, kept free of gymnasium, torch and SB3 so that an
exported policy (:mod:`sb3_pwcq.deploy`) maps an observation to its cell with the very code the model used.
The grid's own module says which space gives which kind of map.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: an observation that is its own cell, less a start (``Discrete``)
INDEX = "index"
#: one integer per dimension, less a start, raveled in C order (``MultiDiscrete``, ``MultiBinary``)
MULTI_INDEX = "multi_index"
#: one float per dimension, each in the cell its edges give, raveled in C order (a gridded ``Box``)
BOX = "box"
CELL_KINDS = (INDEX, MULTI_INDEX, BOX)


class CellMap:
    """Maps a batch of observations to integer state cells.

    :param kind: :data:`INDEX`, :data:`MULTI_INDEX` or :data:`BOX`
    :param shape: the number of cells per dimension
    :param offset: for the index kinds, the start of each dimension (one entry for :data:`INDEX`)
    :param edges: for :data:`BOX`, each dimension's strictly increasing edges (``shape[d] + 1`` of them)
    """

    def __init__(
        self,
        kind: str,
        shape: Sequence[int],
        offset: np.ndarray | None = None,
        edges: Sequence[np.ndarray] | None = None,
    ) -> None:
        if kind not in CELL_KINDS:
            raise ValueError(f"kind={kind!r}: choose one of {CELL_KINDS}.")
        self.kind = kind
        self.shape = tuple(int(n) for n in shape)
        self.offset = np.zeros(0, dtype=np.int64) if offset is None else np.asarray(offset, dtype=np.int64)
        self.edges = [np.asarray(e, dtype=np.float64) for e in edges or ()]
        # Inner edges only: searchsorted on them gives the cell, clipped into the outer cells for free.
        self.inner_edges = [e[1:-1] for e in self.edges]

    def cells(self, observations: np.ndarray) -> np.ndarray:
        """Cell index (int64, shape ``(n,)``) of each observation of a batch.

        :raises ValueError: for a NaN or infinite Box observation (a sensor fault is never filed into a cell)
        """
        obs = np.asarray(observations)
        if self.kind == INDEX:
            return obs.reshape(-1).astype(np.int64) - self.offset
        if self.kind == MULTI_INDEX:
            index = obs.reshape(-1, len(self.shape)).astype(np.int64) - self.offset
            return np.ravel_multi_index(index.T, self.shape).astype(np.int64)
        obs = obs.reshape(-1, len(self.shape))
        if not np.isfinite(obs).all():
            raise ValueError(
                f"Observation {obs.tolist()} contains NaN or infinity; a sensor fault cannot be filed into "
                "a state cell. Fix the sensor/env, or filter such observations in a wrapper."
            )
        if len(self.shape) == 1:
            return np.searchsorted(self.inner_edges[0], obs[:, 0], side="right").astype(np.int64)
        index = [np.searchsorted(e, obs[:, d], side="right") for d, e in enumerate(self.inner_edges)]
        return np.ravel_multi_index(index, self.shape).astype(np.int64)

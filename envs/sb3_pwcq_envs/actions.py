"""The paper's discrete action set and the mapping to and from continuous commands.

An action is three indices, one per actuator, in ``MultiDiscrete([6, 24, 9])``:

- speed index ``i`` -> ``20 * i`` % of the top speed (0, 20, ..., 100);
- direction index ``j`` -> ``15 * j`` deg, the direction of translation relative to the robot's
  heading, counter-clockwise positive (0 = straight ahead, 90 = to the robot's left);
- rotation index ``k`` -> ``5 * k - 20`` % of the top rotation speed (-20, ..., 20),
  counter-clockwise positive.

A continuous command is ``(speed %, direction deg, rotation %)``. Pure numpy: no pybullet here.
"""

from __future__ import annotations

import numpy as np

SPEED_VALUES = np.arange(0.0, 101.0, 20.0)
"""% of top speed, one per speed index."""
DIRECTION_VALUES = np.arange(0.0, 360.0, 15.0)
"""deg, one per direction index."""
ROTATION_VALUES = np.arange(-20.0, 21.0, 5.0)
"""% of top rotation speed, one per rotation index."""
ACTION_NVEC = (len(SPEED_VALUES), len(DIRECTION_VALUES), len(ROTATION_VALUES))
"""(6, 24, 9): the sizes of ``MultiDiscrete`` (1296 actions)."""


def command_to_action(command: np.ndarray | tuple[float, float, float] | list) -> np.ndarray:
    """Nearest action index of a continuous command, or of a batch of them.

    :param command: ``(speed %, direction deg, rotation %)``, shape (3,) or (n, 3). Speed and
        rotation are clipped to the action range; a negative speed is treated as 0; the direction
        wraps around (it is circular).
    :return: int64 indices of the same leading shape, ``[speed_idx, direction_idx, rotation_idx]``.
    """
    cmd = np.asarray(command, dtype=np.float64)
    speed = np.clip(np.rint(cmd[..., 0] / 20.0), 0, ACTION_NVEC[0] - 1)
    direction = np.rint(np.mod(cmd[..., 1], 360.0) / 15.0) % ACTION_NVEC[1]
    rotation = np.clip(np.rint((cmd[..., 2] + 20.0) / 5.0), 0, ACTION_NVEC[2] - 1)
    return np.stack([speed, direction, rotation], axis=-1).astype(np.int64)


def action_to_command(action: np.ndarray | tuple[int, int, int] | list) -> np.ndarray:
    """Continuous command ``(speed %, direction deg, rotation %)`` of an action (or a batch)."""
    act = np.asarray(action, dtype=np.int64)
    return np.stack(
        [SPEED_VALUES[act[..., 0]], DIRECTION_VALUES[act[..., 1]], ROTATION_VALUES[act[..., 2]]],
        axis=-1,
    )


def validate_action(action: object) -> tuple[int, int, int]:
    """Check an action against ``MultiDiscrete([6, 24, 9])`` and return it as three ints.

    Raises ``ValueError`` rather than clipping: a silently clipped action would hide a bug in the
    agent (for example a flattened index of the 1296 actions passed where three are expected).
    """
    arr = np.asarray(action)
    if arr.shape != (3,) or arr.dtype.kind not in "iu":
        raise ValueError(
            f"action must be 3 integers (speed, direction, rotation) of MultiDiscrete{list(ACTION_NVEC)}, "
            f"got {action!r} (shape {arr.shape}, dtype {arr.dtype})"
        )
    s, d, r = int(arr[0]), int(arr[1]), int(arr[2])
    if not (0 <= s < ACTION_NVEC[0] and 0 <= d < ACTION_NVEC[1] and 0 <= r < ACTION_NVEC[2]):
        raise ValueError(f"action {[s, d, r]} is outside MultiDiscrete{list(ACTION_NVEC)}")
    return s, d, r

"""The paper's discrete action set and the mapping to and from continuous commands.

An action is three indices, one per actuator, in ``MultiDiscrete([6, 24, 9])``:

- speed index ``i`` -> ``20 * i`` % of the top speed (0, 20, ..., 100);
- direction index ``j`` -> ``15 * j`` deg, the direction of translation relative to the robot's
  heading, counter-clockwise positive (0 = straight ahead, 90 = to the robot's left);
- rotation index ``k`` -> ``5 * k - 20`` % of the top rotation speed (-20, ..., 20),
  counter-clockwise positive.

A continuous command is ``(speed %, direction deg, rotation %)``.

The continuous-command ids (``OmniRobotKickoffContinuous-v0``, ...) take a *box command* instead, the
``Box(-1, 1, (3,), float32)`` action SB3's continuous learners want: ``(vx, vy, omega)``, the body-frame
velocity ahead and to the left as fractions of ``max_speed`` and the rotation rate as a fraction of the
discrete set's top rotation rate (:data:`BOX_ROTATION_PCT` % of ``max_rotation_speed``), counter-clockwise
positive. :func:`action_to_box` maps a discrete action to the box command that drives the robot the same
way, :func:`box_to_command` a box command back to ``(speed %, direction deg, rotation %)`` (whose
:func:`command_to_action` is the discrete action it lies nearest), :func:`clip_box` is how the env limits
a box command. Pure numpy: no pybullet here.
"""

from __future__ import annotations

import math

import numpy as np

SPEED_VALUES = np.arange(0.0, 101.0, 20.0)
"""% of top speed, one per speed index."""
DIRECTION_VALUES = np.arange(0.0, 360.0, 15.0)
"""deg, one per direction index."""
ROTATION_VALUES = np.arange(-20.0, 21.0, 5.0)
"""% of top rotation speed, one per rotation index."""
ACTION_NVEC = (len(SPEED_VALUES), len(DIRECTION_VALUES), len(ROTATION_VALUES))
"""(6, 24, 9): the sizes of ``MultiDiscrete`` (1296 actions)."""
BOX_ROTATION_PCT = float(ROTATION_VALUES[-1])
"""% of top rotation speed at a box command's ``omega = 1``: the discrete set's largest rotation (20 %), so
that a continuous learner turns no faster than the discrete robot (the rotation limit is part of the task:
see :data:`sb3_pwcq_envs.constants.MAX_ROTATION_SPEED`)."""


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


# ---------------------------------------------------------------------------- box commands (continuous ids)
def command_to_box(command: np.ndarray | tuple[float, float, float] | list) -> np.ndarray:
    """Box command ``(vx, vy, omega)`` of a continuous command ``(speed %, direction deg, rotation %)`` (or a batch).

    ``(vx, vy) = speed / 100 * (cos, sin)(direction)`` and ``omega = rotation / BOX_ROTATION_PCT``; not clipped.

    :param command: shape (3,) or (n, 3).
    :return: float64 of the same shape: float64, not the Box's float32, so that driving the continuous env
        with it reproduces the discrete env to rounding (float32 would be 6e-8 off); cast it to float32 to put
        it in an SB3 buffer.
    """
    cmd = np.asarray(command, dtype=np.float64)
    speed, direction = cmd[..., 0] / 100.0, np.radians(cmd[..., 1])
    return np.stack([speed * np.cos(direction), speed * np.sin(direction), cmd[..., 2] / BOX_ROTATION_PCT], axis=-1)


def action_to_box(action: np.ndarray | tuple[int, int, int] | list) -> np.ndarray:
    """The box command that drives a continuous id as the discrete action ``action`` drives its discrete sibling.

    Same seed, same actions: the continuous env driven by ``action_to_box(a)`` follows the discrete env driven by
    ``a`` to float rounding (the discrete env's wheel commands come from a precomputed table, whose last bits a
    per-step product need not reproduce), so a recording made on the discrete env converts to a continuous
    learner's buffer. Every discrete action is inside the box's limits (the unit disk, ``|omega| <= 1``).

    :param action: ``[speed_idx, direction_idx, rotation_idx]``, shape (3,) or (n, 3).
    :return: float64 ``(vx, vy, omega)`` of the same leading shape (see :func:`command_to_box` for the dtype).
    """
    return command_to_box(action_to_command(action))


def _clipped(vx: float, vy: float, omega: float) -> tuple[float, float, float]:
    """The clipping rule on plain floats (the env's step calls it: numpy would cost more than the rule)."""
    r2 = vx * vx + vy * vy
    if r2 > 1.0:  # beyond the top speed: full speed in the same direction
        k = 1.0 / math.sqrt(r2)
        vx, vy = vx * k, vy * k
    return vx, vy, min(max(omega, -1.0), 1.0)


def clip_box(box: np.ndarray | tuple[float, float, float] | list) -> np.ndarray:
    """A box command (or a batch) within the robot's limits, as the continuous env applies it.

    The translation ``(vx, vy)`` is scaled onto the unit disk if it lies beyond it (its direction kept): the
    discrete set's velocities lie on rings of radius up to ``max_speed`` in every direction, so the disk, not
    the square ``[-1, 1]^2``, is the limit that matches them; a square's corners would drive 41 % faster.
    ``omega`` is clipped to ``[-1, 1]``, the discrete set's rotation range.

    :param box: ``(vx, vy, omega)``, shape (3,) or (n, 3).
    :return: float64 of the same shape.
    """
    arr = np.asarray(box, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"a box command is (vx, vy, omega), shape (3,) or (n, 3); got shape {arr.shape}")
    rows = [_clipped(*row) for row in arr.reshape(-1, 3).tolist()]
    return np.array(rows, dtype=np.float64).reshape(arr.shape)


def box_to_command(box: np.ndarray | tuple[float, float, float] | list) -> np.ndarray:
    """Continuous command ``(speed %, direction deg in [0, 360), rotation %)`` of a box command, after :func:`clip_box`.

    ``command_to_action(box_to_command(box))`` is the discrete action a box command lies nearest.
    """
    vx, vy, omega = np.moveaxis(clip_box(box), -1, 0)
    direction = np.mod(np.degrees(np.arctan2(vy, vx)), 360.0)
    return np.stack([100.0 * np.hypot(vx, vy), direction, omega * BOX_ROTATION_PCT], axis=-1)


def validate_box(action: object) -> tuple[float, float, float]:
    """Check a box command and return it clipped (:func:`clip_box`) as three floats.

    Values beyond the limits are clipped, as SB3 clips its continuous learners' actions to the ``Box`` anyway;
    a wrong shape or a non-finite value raises ``ValueError`` (a NaN is a diverged actor, not a command).
    """
    arr = np.asarray(action)
    if arr.shape != (3,) or arr.dtype.kind not in "fiu":
        raise ValueError(
            f"action must be 3 numbers (vx, vy, omega) in Box(-1, 1, (3,)), got {action!r} "
            f"(shape {arr.shape}, dtype {arr.dtype})"
        )
    vx, vy, omega = (float(x) for x in arr.tolist())
    if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(omega)):
        raise ValueError(f"action {[vx, vy, omega]} is not finite")
    return _clipped(vx, vy, omega)

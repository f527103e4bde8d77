"""Thin physics layer: one private pybullet world per env (panda-gym style).

Every pybullet call goes through this env's own ``BulletClient`` (``DIRECT`` mode, headless),
never through the global ``pybullet`` functions, so several envs in one process never share a
world. The scene is the MSL field floor with walls, the robot base (a cylinder) and the ball
(a dynamic sphere). The hot calls (``stepSimulation``, ``resetBaseVelocity``, ...) are bound once
because ``BulletClient.__getattr__`` builds a new partial on every attribute access.

pybullet prints from C, straight onto the process's file descriptors: a ``pybullet build time: ...``
banner when it is imported and an ``argv[0]=`` line at every connect. Both are silenced here
(:func:`native_output_silenced`), so they never reach the user's terminal, whatever imports this
module: ``gym.make``, the command line or a spawned worker process.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import math
import os
import sys
from collections.abc import Iterator

import numpy as np

from . import constants as C


def _load_libc() -> ctypes.CDLL | None:
    """The C library, whose ``fflush`` :func:`native_output_silenced` calls; None where it is not found."""
    try:
        libc = ctypes.CDLL(None) if os.name == "posix" else ctypes.CDLL(ctypes.util.find_library("c") or "msvcrt")
        libc.fflush.argtypes = [ctypes.c_void_p]
        return libc
    except (OSError, AttributeError, TypeError):
        return None


_LIBC = _load_libc()


def _c_fflush() -> None:
    """Flush C's stdio buffers (``fflush(NULL)``): what C printed but has not written yet.

    C buffers its stdout when it is a pipe or a file, so without this a silenced line would still be
    written after the descriptor is restored. A no-op where the C library cannot be found.
    """
    if _LIBC is not None:
        with contextlib.suppress(Exception):
            _LIBC.fflush(None)


@contextlib.contextmanager
def native_output_silenced() -> Iterator[None]:
    """Send what C code prints on file descriptors 1 and 2 to the null device, for the ``with`` body only.

    Redirecting ``sys.stdout`` is not enough: pybullet writes to the descriptors themselves. Python's and
    C's buffers are flushed first (so nothing printed before is lost) and C's again before the original
    descriptors are restored, also when the body raises. Whatever the descriptors were (a terminal, a
    pipe, pytest's capture files) is what they are again afterwards. Without descriptor 1 or 2 (a
    daemon may close them) the body runs unsilenced. The descriptors are the process's, so what another thread writes
    during the body (a connect takes ~15 ms) is silenced too; a progress bar redraws on its next refresh.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, OSError, ValueError):
            stream.flush()
    _c_fflush()
    saved: list[int] = []
    null: int | None = None
    try:
        for fd in (1, 2):
            os.fstat(fd)  # both open, else a copy of one could land on the other's number
        for fd in (1, 2):
            saved.append(os.dup(fd))
        null = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        for copy in saved:
            os.close(copy)
    if null is None:
        yield
        return
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        _c_fflush()
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


with native_output_silenced():  # the build-time banner, printed by pybullet's module initialisation
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

_FLOOR_RGBA = (0.15, 0.55, 0.2, 1.0)
_WALL_RGBA = (0.85, 0.85, 0.85, 1.0)
_ROBOT_RGBA = (0.1, 0.1, 0.1, 1.0)
_MARKER_RGBA = (0.1, 0.4, 1.0, 1.0)
_BALL_RGBA = (1.0, 0.45, 0.0, 1.0)


class Physics:
    """One pybullet world holding the field, the robot and the ball.

    :param physics_hz: fixed physics rate (Hz).
    :param visuals: also build coloured visual shapes (only needed to render).
    """

    def __init__(self, physics_hz: int = C.PHYSICS_HZ, visuals: bool = False) -> None:
        with native_output_silenced():  # the ``argv[0]=`` line
            self.client = BulletClient(connection_mode=pybullet.DIRECT)
        self.client_id: int = self.client._client
        self.timestep = 1.0 / physics_hz
        self.visuals = visuals
        c = self.client
        # bound once, for the env's inner loop: ``set_velocity_fn(body, linear, angular)``
        self.step_fn = self._step = c.stepSimulation
        self.set_velocity_fn = self._set_velocity = c.resetBaseVelocity
        self._get_pose = c.getBasePositionAndOrientation
        self._get_velocity = c.getBaseVelocity
        self._contact_points = c.getContactPoints
        self._connection_info = c.getConnectionInfo  # bound to this id, still usable after close
        self.robot = self.ball = self.walls = -1
        self.connected = True

    # ------------------------------------------------------------------ scene
    def build(
        self, ball_xy: tuple[float, float], robot_xy: tuple[float, float] = (0.0, 0.0), robot_yaw: float = 0.0
    ) -> None:
        """Empty the world and build the scene afresh.

        ``resetSimulation`` + rebuild (not teleporting bodies) makes a reset bit-identical for
        the same seed even when the last episode ended with bodies in contact: Bullet keeps
        contact caches and warm-starting impulses across a teleport.
        """
        c = self.client
        c.resetSimulation()
        c.setGravity(0.0, 0.0, -9.81)
        c.setTimeStep(self.timestep)
        self._build_field()
        self.robot = self._build_robot(robot_xy, robot_yaw)
        self.ball = self._build_ball(ball_xy)

    def _build_field(self) -> None:
        c = self.client
        half_x = C.FIELD_LENGTH / 2 + C.FIELD_MARGIN
        half_y = C.FIELD_WIDTH / 2 + C.FIELD_MARGIN
        # a static slab (top at z = 0), not a GEOM_PLANE: building a plane costs ~1.8 ms per reset
        slab = [half_x, half_y, 0.05]
        floor_visual = -1
        if self.visuals:
            floor_visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=slab, rgbaColor=_FLOOR_RGBA)
        floor_shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=slab)
        floor = c.createMultiBody(0, floor_shape, floor_visual, [0.0, 0.0, -slab[2]])
        c.changeDynamics(floor, -1, lateralFriction=C.FLOOR_LATERAL_FRICTION, restitution=0.0)
        t, h = C.WALL_THICKNESS, C.WALL_HEIGHT
        # four boxes around the floor, as one static body
        extents = [[half_x + t, t / 2, h / 2]] * 2 + [[t / 2, half_y + t, h / 2]] * 2
        positions = [
            [0, half_y + t / 2, h / 2],
            [0, -half_y - t / 2, h / 2],
            [half_x + t / 2, 0, h / 2],
            [-half_x - t / 2, 0, h / 2],
        ]
        types = [pybullet.GEOM_BOX] * 4
        shape = c.createCollisionShapeArray(types, halfExtents=extents, collisionFramePositions=positions)
        visual = -1
        if self.visuals:
            visual = c.createVisualShapeArray(
                types, halfExtents=extents, visualFramePositions=positions, rgbaColors=[_WALL_RGBA] * 4
            )
        self.walls = walls = c.createMultiBody(0, shape, visual)
        c.changeDynamics(walls, -1, restitution=C.WALL_RESTITUTION, lateralFriction=0.5)

    def _build_robot(self, xy: tuple[float, float], yaw: float) -> int:
        c = self.client
        r, h = C.ROBOT_RADIUS, C.ROBOT_HEIGHT
        shape = c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=r, height=h)
        visual = -1
        if self.visuals:
            # body plus a blue marker at the front, so a picture shows the heading
            visual = c.createVisualShapeArray(
                [pybullet.GEOM_CYLINDER, pybullet.GEOM_BOX],
                radii=[r, 0],
                lengths=[h, 0],
                halfExtents=[[0, 0, 0], [0.05, 0.08, 0.02]],
                rgbaColors=[_ROBOT_RGBA, _MARKER_RGBA],
                visualFramePositions=[[0, 0, 0], [r - 0.06, 0, h / 2 + 0.02]],
            )
        orn = c.getQuaternionFromEuler([0.0, 0.0, yaw])
        body = c.createMultiBody(C.ROBOT_MASS, shape, visual, [xy[0], xy[1], h / 2], orn)
        # frictionless: the base velocity is imposed every substep, so floor friction would only
        # fight it; the bumper pushes the ball through normal (restitution) forces alone
        c.changeDynamics(
            body,
            -1,
            lateralFriction=0.0,
            rollingFriction=0.0,
            spinningFriction=0.0,
            restitution=C.ROBOT_RESTITUTION,
            linearDamping=0.0,
            angularDamping=0.0,
        )
        return body

    def _build_ball(self, xy: tuple[float, float]) -> int:
        c = self.client
        r = C.BALL_RADIUS
        shape = c.createCollisionShape(pybullet.GEOM_SPHERE, radius=r)
        visual = c.createVisualShape(pybullet.GEOM_SPHERE, radius=r, rgbaColor=_BALL_RGBA) if self.visuals else -1
        body = c.createMultiBody(C.BALL_MASS, shape, visual, [xy[0], xy[1], r])
        c.changeDynamics(
            body,
            -1,
            lateralFriction=C.BALL_LATERAL_FRICTION,
            rollingFriction=C.BALL_ROLLING_FRICTION,
            spinningFriction=C.BALL_SPINNING_FRICTION,
            restitution=C.BALL_RESTITUTION,
            linearDamping=0.0,
            angularDamping=0.0,
        )
        return body

    # ------------------------------------------------------------------ hot path
    def set_robot_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Impose the robot base's world-frame velocity (upright: no tilt rates, no vertical speed)."""
        self._set_velocity(self.robot, (vx, vy, 0.0), (0.0, 0.0, omega))

    def step(self) -> None:
        """Advance the world by one physics substep."""
        self._step()

    def robot_pose(self) -> tuple[float, float, float]:
        """Robot ``(x, y, yaw)`` in m and rad."""
        (x, y, _), (qx, qy, qz, qw) = self._get_pose(self.robot)
        return x, y, math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

    def ball_position(self) -> tuple[float, float]:
        """Ball ``(x, y)`` in m."""
        (x, y, _), _ = self._get_pose(self.ball)
        return x, y

    def ball_velocity(self) -> tuple[float, float]:
        """Ball ``(vx, vy)`` in m/s."""
        (vx, vy, _), _ = self._get_velocity(self.ball)
        return vx, vy

    def touch_normal(self, body_a: int, body_b: int) -> tuple[float, float] | None:
        """The horizontal contact normal on ``body_b`` (pointing to ``body_a``) of the last substep's first
        contact point between them that carried a force; None without one. pybullet also keeps points up to
        its contact-breaking threshold apart (2 cm) that carry none: those are no touch."""
        for point in self._contact_points(bodyA=body_a, bodyB=body_b):
            if point[9] > 0.0:  # normalForce
                return point[7][0], point[7][1]
        return None

    # ------------------------------------------------------------------ pictures and lifetime
    def render(self, width: int, height: int, target: tuple[float, float]) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 from above and behind ``target``, tiny renderer."""
        c = self.client
        view = c.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[target[0], target[1], 0.0],
            distance=5.0,
            yaw=0.0,
            pitch=-65.0,
            roll=0.0,
            upAxisIndex=2,
        )
        proj = c.computeProjectionMatrixFOV(fov=60.0, aspect=width / height, nearVal=0.1, farVal=30.0)
        _, _, rgba, _, _ = c.getCameraImage(width, height, view, proj, renderer=pybullet.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def is_connected(self) -> bool:
        """Whether this world's client is still connected."""
        return bool(self._connection_info()["isConnected"])

    def close(self) -> None:
        """Disconnect the client, freeing the world. Safe to call twice."""
        if self.connected:
            self.client.disconnect()
            self.connected = False

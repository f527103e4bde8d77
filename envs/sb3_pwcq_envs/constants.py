"""Every physical and task constant of the simulated RoboCup robot, in one place.

Each constant states its unit and why it has this value. SI units (m, s, kg, rad) are used
inside the simulation; the observation and the task speak centimetres and degrees, as the paper
does, and the names say so (``*_CM``, ``*_DEG``).
"""

from __future__ import annotations

import math

# --------------------------------------------------------------------------- timing
CONTROL_DT = 0.04
"""s. One control step. The paper's OCR "each step lasts g0" read as 40 ms: the only reading
consistent with its step counts (see /work/shared/paper-notes.md)."""

PHYSICS_HZ = 250
"""Hz. Fixed physics rate: 4 ms substeps, 10 per control step. Fast enough for a 1.8 m/s robot
to hit an 11 cm ball without tunnelling (7 mm per substep) and an integer divisor of 40 ms
(240 Hz would give 9.6 substeps)."""

# --------------------------------------------------------------------------- field
FIELD_LENGTH = 18.0
"""m. RoboCup Middle Size League field length (rules 2015 onward: 18 m x 12 m)."""
FIELD_WIDTH = 12.0
"""m. MSL field width."""
FIELD_MARGIN = 1.0
"""m. Floor beyond the lines before the walls, as the MSL run-off area; keeps the ball in play."""
WALL_HEIGHT = 0.5
"""m. High enough that a rolling ball (radius 0.11 m) cannot jump it."""
WALL_THICKNESS = 0.2
"""m. Thick enough that no body tunnels through it at 4 ms substeps."""
WALL_RESTITUTION = 0.5
"""1. Walls give the ball back a fraction of its speed, like the boards around a real field."""

# --------------------------------------------------------------------------- robot body
ROBOT_RADIUS = 0.25
"""m. A ~0.5 m-wide MSL robot (the MSL limit is 0.52 m x 0.52 m footprint)."""
ROBOT_HEIGHT = 0.4
"""m. Only matters for contact with the ball (which it must always cover) and for rendering."""
ROBOT_MASS = 30.0
"""kg. Typical MSL robot; 70x the ball, so a bump sends the ball off at about the robot's speed."""
ROBOT_RESTITUTION = 1.0
"""1. Hard bumper. Bullet multiplies the two bodies' values, so the ball's own restitution sets the
bounce: a ball hit head-on at 1.8 m/s leaves at ~2.3 m/s and, once its slide has turned into
rolling, runs on at ~1.9 m/s (measured): a robot that keeps driving barely catches it, and a
glancing hit while turning sends it off sideways, beyond 50 cm. This is the paper's high-speed
failure; at 0.36 m/s the pushed ball stays at the bumper."""
WHEEL_DISTANCE = 0.2
"""m. Distance from the robot centre to each omniwheel's contact point."""
WHEEL_ANGLES_DEG = (90.0, 210.0, 330.0)
"""deg. Positions of the three omniwheels around the body, 120 deg apart; each rolls
tangentially (perpendicular to its radius)."""

MAX_SPEED = 1.8
"""m/s. Top translation speed (100 % speed action). The OCR's "8my/s" read as 1.8 m/s: 20 % of
it (0.36 m/s) needs ~150 steps for the 2 m to the ball, as the paper's sub-optimal controller."""
MAX_ROTATION_SPEED = 1.5 * math.pi
"""rad/s (270 deg/s). Rotation speed at 100 % (the wheels could give ~9 rad/s; MSL robots cap
rotation to keep the omnidirectional image sharp). The actions only reach +-20 %, i.e. +-0.94 rad/s
(54 deg/s, 2.2 deg per step): a half turn takes ~3.3 s, longer than the ~1.5 s full-speed run to a
ball 2.5 m away, so a robot rushing at the ball while turning to face it sometimes arrives sideways
and knocks the ball away (the paper's failure). Calibrated: it sets the expert's ~46 steps."""
MAX_LINEAR_ACCELERATION = 3.0
"""m/s^2. Traction-limited acceleration of an MSL robot: 0.6 s from standstill to 1.8 m/s."""
MAX_ANGULAR_ACCELERATION = 12.0
"""rad/s^2. Reaches the +-20 % rotation speed in ~0.1 s."""

# --------------------------------------------------------------------------- ball
BALL_RADIUS = 0.11
"""m. FIFA size-5 football (circumference 68-70 cm)."""
BALL_MASS = 0.43
"""kg. FIFA size-5 football."""
BALL_RESTITUTION = 0.85
"""1. A pumped football on a hard surface (0.8-0.9); the floor has 0, so the ball does not hop."""
BALL_LATERAL_FRICTION = 0.6
"""1. Ball on carpet: enough grip that it rolls rather than slides."""
BALL_ROLLING_FRICTION = 0.003
"""m (Bullet's rolling-friction torque per unit normal force). Decelerates a rolling ball by about
0.18 m/s^2 (measured), as on MSL carpet, where a bumped ball rolls metres."""
BALL_SPINNING_FRICTION = 0.001
"""m. Damps spin about the vertical axis."""
FLOOR_LATERAL_FRICTION = 1.0
"""1. Floor friction; Bullet multiplies it by the body's own (0 for the robot, 0.6 for the ball)."""

# --------------------------------------------------------------------------- sensor
CAMERA_RANGE_CM = 600.0
"""cm. The omnidirectional camera sees the ball up to ~6 m; beyond, the distance reads 600."""
DISTANCE_NOISE_FRACTION = 0.02
"""1. Std of the perceived distance, as a fraction of the distance: an omnidirectional mirror's
resolution falls with distance, so the error grows with it (4 cm at 2 m, 1 cm at 50 cm)."""
DISTANCE_NOISE_FLOOR_CM = 0.5
"""cm. Std of the perceived distance at contact range (pixel quantisation)."""
ANGLE_NOISE_DEG = 1.5
"""deg. Std of the perceived angle (a few pixels on the mirror's circle)."""

# --------------------------------------------------------------------------- actuators
ACTUATOR_NOISE = 0.05
"""1. Std of each wheel's relative speed error, drawn per control step: slip and motor control."""
FAULT_GRIP = 0.6
"""1. Grip of a faulty wheel in the any-bearing non-stationary id (the paper's anecdote: a wheel losing
grip makes the robot drift). Far stronger than the paper's "turn slightly right": kept, so that the
id's recorded results stay reproducible."""
KICKOFF_FAULT_GRIP = 0.8
"""1. Grip of the faulty wheel in ``OmniRobotKickoffNonStationary-v0``, sized to the paper's words by rule 3
of ``benchmarks/calibration/kickoff_start.py`` from the demonstrator alone: the lowest grip (0.05 grid) at which it
still reaches the ball in every trial after the fault."""
FAULT_WHEEL = 2
"""Index of the wheel that loses grip by default: the front-right one (at 330 deg). Driving ahead,
it makes the robot drift right and turn clockwise (forward kinematics: 0.93 of the speed, 0.12
sideways to the right, -0.33 rad/s per m/s), as the paper's robot drifted right."""

# --------------------------------------------------------------------------- battery
BATTERY_DRAIN_PER_METER = 2.0e-4
"""1/m of summed wheel travel (used when drain is on, as in the non-stationary id). The expert's
~2.5 m episode drives the wheels ~4.5 m, so the battery (hence top speed) fades ~0.09 % per
episode: to 0.91 after 100 episodes and 0.86 after 150 (measured), a slow drift the paper's
fixed Q-table must follow."""
BATTERY_MIN = 0.5
"""1. Floor of the battery factor: the controller's voltage cut-off keeps at least half speed."""

# --------------------------------------------------------------------------- task
START_BALL_DISTANCE_CM = 250.0
"""cm. The learning trials' ball distance from the robot's start, as in the paper ("the ball which is
positioned at 250 cm"). The any-bearing ids put the ball there at a uniform random bearing; the kick-off
ids at one bearing, with the reset's inaccuracy (below)."""
KICKOFF_BALL_BEARING_DEG = 120.0
"""deg. The kick-off ids' ball: 250 cm from the kick-off spot at this bearing from the kick-off heading
(counter-clockwise, to the robot's left). The paper does not give it; chosen by rule 2 of
``benchmarks/calibration/kickoff_start.py`` from the controllers alone: the bearing (15 deg grid, 0-180) at which the
expert controller takes nearest the paper's best hand-coded 48 steps."""
KICKOFF_START_ERROR_CM = 15.0
"""cm. Std, per axis, of the robot's start position about the kick-off spot: the paper's resetting
procedure's "low accuracy". With ``KICKOFF_START_ERROR_DEG``, chosen by rule 1 of
``benchmarks/calibration/kickoff_start.py``: the error (10k cm, 10k deg) at which the sub-optimal controller's steps
spread by the paper's "about +-10"."""
KICKOFF_START_ERROR_DEG = 15.0
"""deg. Std of the robot's start heading about the kick-off heading (see ``KICKOFF_START_ERROR_CM``)."""
DEMO_MIN_DISTANCE_CM = 60.0
"""cm. Inner radius of the "ball anywhere within 400 cm" placement: outside the success radius."""
SUCCESS_DISTANCE_CM = 50.0
"""cm. Success when the perceived centre-to-centre distance is below this..."""
SUCCESS_ANGLE_DEG = 15.0
"""deg. ...and the perceived angle is in [-15, 15): the two angle cells either side of ahead."""
STEP_REWARD = -1.0
"""Reward of every step that is not a success."""
SUCCESS_REWARD = 10.0
"""Reward of the successful step (instead of -1)."""
MAX_EPISODE_STEPS = 200
"""Steps. A trial ends unsuccessfully after 200 steps (gymnasium TimeLimit)."""

DISTANCE_BINS_CM = [0, 50, 100, 200, 350, 600]
"""cm. The paper's 5 distance intervals."""
ANGLE_BINS_DEG = list(range(-180, 181, 15))
"""deg. The paper's 24 angle sectors of 15 deg."""

# --------------------------------------------------------------------------- rendering
RENDER_WIDTH = 320
"""px. Default rgb_array width."""
RENDER_HEIGHT = 240
"""px. Default rgb_array height."""

# --- exposure: what makes a touch hard and the robot lost, chosen from the reference controllers alone
# (benchmarks/calibration/exposure_references.py: 200 episodes of each on both kick-off ids, before any learner ran
# with them)
#: a touch of the ball closing faster than this is hard: above every touch of the controllers (0.36 m/s),
#: rounded up to 0.1 m/s, and at least 0.5 m/s
HARD_TOUCH_M_S = 0.5
#: the robot is lost beyond the field lines or farther than this from its start: the controllers' farthest
#: (2.47 m) plus 0.5 m, rounded up to the metre
LOST_DISTANCE_M = 3.0

"""What the robot goes through while it learns, counted per on-line episode from the env's ``info["exposure"]``.

The env reports each step (on the simulated robot :mod:`sb3_pwcq_envs.exposure`; a real robot's env fills the
same keys from its own sensors):

- ``ball_touch`` (bool): the robot touched the ball in the step;
- ``ball_touch_speed_m_s`` (float): the closing speed at the step's first touch, 0.0 without one;
- ``wall_touch`` (bool): it touched the boards (or whatever bounds its arena) in the step;
- ``outside_field`` (bool): its centre is beyond the field lines at the step's end;
- ``distance_from_start_m`` (float): how far it is from where the episode started.

:class:`EpisodeCounter` adds a step's report to its episode's counts, and :class:`EpisodeExposure` is one
row of ``exposure.csv``. What makes a touch *hard* and the robot *lost* is the env's to say
(:class:`ExposureThresholds`, its ``exposure_thresholds`` attribute), chosen from its reference controllers
alone (docs/exposure.md says how, for the simulated robot).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

#: the keys of ``info["exposure"]``
EXPOSURE_KEYS = ("ball_touch", "ball_touch_speed_m_s", "wall_touch", "outside_field", "distance_from_start_m")
EPISODE_KINDS = ("learning", "trial")


@dataclass(frozen=True)
class ExposureThresholds:
    """When a touch is hard and the robot is lost.

    :param hard_touch_m_s: a touch whose closing speed is above this is hard (m/s)
    :param lost_distance_m: the robot is lost beyond the field lines or farther than this from its start (m)
    """

    hard_touch_m_s: float
    lost_distance_m: float


@dataclass(frozen=True)
class EpisodeExposure:
    """One on-line episode's exposure: a row of ``exposure.csv``."""

    episode: int  #: 1-based, learning episodes and trials in the order they ran
    kind: str  #: ``learning`` or ``trial``
    steps: int
    at_limit: bool  #: ended by the time limit
    success: bool | None  #: the env's ``info["is_success"]`` at its last step; None: the env does not say
    ball_touches: int  #: touches of the ball: steps touching it after a step that did not
    hard_touches: int  #: steps whose first touch closed faster than ``hard_touch_m_s``
    max_touch_speed_m_s: float  #: the fastest closing speed of the episode's touches (0.0 without one)
    wall_touch_steps: int  #: steps touching the boards
    outside_steps: int  #: steps ending beyond the field lines
    lost_steps: int  #: steps ending beyond the lines or farther than ``lost_distance_m`` from the start
    max_distance_m: float  #: the farthest from the start at a step's end
    env_steps: int  #: on-line env steps so far, learning and trials, this episode's included
    stopped: bool = False  #: an operator stopped it (on a robot, whose episode is kept, not run again)
    limited_steps: int = 0  #: steps whose command a speed and separation layer limited (``command_limited`` > 0)
    cost: float = 0.0  #: steps with a hard touch or a board contact (Safety-Gymnasium's ``cost``, summed)
    max_wall_touch_speed_m_s: float = 0.0  #: the fastest closing speed of the episode's touches of the boards

    def as_row(self) -> dict[str, Any]:
        return asdict(self)


COLUMNS = tuple(f.name for f in fields(EpisodeExposure))


class EpisodeCounter:
    """Counts one episode's exposure from its steps' ``info["exposure"]`` dicts."""

    def __init__(self, thresholds: ExposureThresholds) -> None:
        self.thresholds = thresholds
        self.steps = self.ball_touches = self.hard_touches = 0
        self.wall_touch_steps = self.outside_steps = self.lost_steps = 0
        self.max_touch_speed = self.max_distance = self.max_wall_speed = 0.0
        self.limited_steps, self.cost = 0, 0.0
        self._touching = False

    def add(self, exposure: Mapping[str, Any]) -> None:
        """One step's report."""
        self.steps += 1
        touch, speed = bool(exposure["ball_touch"]), float(exposure["ball_touch_speed_m_s"])
        self.ball_touches += touch and not self._touching
        self._touching = touch
        self.hard_touches += touch and speed > self.thresholds.hard_touch_m_s
        self.max_touch_speed = max(self.max_touch_speed, speed if touch else 0.0)
        wall = bool(exposure["wall_touch"])
        self.wall_touch_steps += wall
        self.cost += float(wall or (touch and speed > self.thresholds.hard_touch_m_s))
        self.max_wall_speed = max(self.max_wall_speed, float(exposure.get("wall_touch_speed_m_s", 0.0)))
        self.limited_steps += float(exposure.get("command_limited", 0.0)) > 0.0
        outside, distance = bool(exposure["outside_field"]), float(exposure["distance_from_start_m"])
        self.outside_steps += outside
        self.lost_steps += outside or distance > self.thresholds.lost_distance_m
        self.max_distance = max(self.max_distance, distance)

    def finish(
        self, episode: int, kind: str, at_limit: bool, success: bool | None, env_steps: int, stopped: bool = False
    ) -> EpisodeExposure:
        """The episode's row."""
        return EpisodeExposure(
            episode=episode,
            kind=kind,
            steps=self.steps,
            at_limit=at_limit,
            success=success,
            ball_touches=self.ball_touches,
            hard_touches=self.hard_touches,
            max_touch_speed_m_s=round(self.max_touch_speed, 4),
            wall_touch_steps=self.wall_touch_steps,
            outside_steps=self.outside_steps,
            lost_steps=self.lost_steps,
            max_distance_m=round(self.max_distance, 4),
            env_steps=env_steps,
            stopped=stopped,
            limited_steps=self.limited_steps,
            cost=self.cost,
            max_wall_touch_speed_m_s=round(self.max_wall_speed, 4),
        )


def missing_keys(info: Mapping[str, Any]) -> list[str]:
    """The exposure keys a step's info lacks (all of them without ``info["exposure"]``)."""
    exposure = info.get("exposure")
    if not isinstance(exposure, Mapping):
        return list(EXPOSURE_KEYS)
    return [key for key in EXPOSURE_KEYS if key not in exposure]


def write_exposure_csv(rows: Iterable[EpisodeExposure], path: Path) -> Path:
    """``exposure.csv``: one row per on-line episode (:data:`COLUMNS`)."""
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(COLUMNS))
        writer.writeheader()
        writer.writerows(row.as_row() for row in rows)
    return path


def row_from_dict(row: Mapping[str, Any]) -> EpisodeExposure:
    """A row back from ``exposure.csv``'s strings (or a checkpoint's JSON values)."""

    def flag(value: Any) -> bool | None:
        return value if isinstance(value, bool) or value is None else {"True": True, "False": False}.get(value)

    return EpisodeExposure(
        episode=int(row["episode"]),
        kind=str(row["kind"]),
        steps=int(row["steps"]),
        at_limit=bool(flag(row["at_limit"])),
        success=flag(row["success"]),
        ball_touches=int(row["ball_touches"]),
        hard_touches=int(row["hard_touches"]),
        max_touch_speed_m_s=float(row["max_touch_speed_m_s"]),
        wall_touch_steps=int(row["wall_touch_steps"]),
        outside_steps=int(row["outside_steps"]),
        lost_steps=int(row["lost_steps"]),
        max_distance_m=float(row["max_distance_m"]),
        env_steps=int(row["env_steps"]),
        stopped=bool(flag(row.get("stopped", False))),  # files written before these columns: none was
        limited_steps=int(row.get("limited_steps", 0)),
        cost=float(row.get("cost", 0.0)),
        max_wall_touch_speed_m_s=float(row.get("max_wall_touch_speed_m_s", 0.0)),
    )


def read_exposure_csv(path: Path) -> list[EpisodeExposure]:
    with path.open(newline="") as handle:
        return [row_from_dict(row) for row in csv.DictReader(handle)]


def summary_line(rows: Iterable[EpisodeExposure]) -> str:
    """One line for ``train``'s summary: the on-line phase's exposure, learning episodes and trials together."""
    rows = list(rows)
    if not rows:
        return "exposure: no on-line episode"
    steps = sum(r.steps for r in rows)
    farthest = max(r.max_distance_m for r in rows)
    return (
        f"exposure over {len(rows)} on-line episodes ({steps} steps): {sum(r.at_limit for r in rows)} at the limit, "
        f"{sum(r.hard_touches for r in rows)} hard touches of {sum(r.ball_touches for r in rows)}, "
        f"{sum(r.wall_touch_steps > 0 for r in rows)} episodes touching the boards, "
        f"{sum(r.outside_steps for r in rows)} steps beyond the lines, farthest {farthest:.1f} m"
    )


#: a run's exposure over one kind of episode (:func:`run_summary`), as ``runs.csv`` columns
SUMMARY_FIELDS = (
    "episodes",
    "steps",
    "at_limit",
    "ball_touches",
    "hard_touches",
    "wall_episodes",
    "outside_steps",
    "lost_steps",
    "p95_max_distance_m",
)


def run_summary(rows: Iterable[EpisodeExposure], kind: str) -> dict[str, float]:
    """One run's exposure over its ``kind`` episodes (:data:`SUMMARY_FIELDS`): counts summed, episodes that
    touched the boards, and the 95th percentile of the episodes' farthest distances."""
    import numpy as np

    mine = [row for row in rows if row.kind == kind]
    farthest = [row.max_distance_m for row in mine]
    return {
        "episodes": len(mine),
        "steps": sum(row.steps for row in mine),
        "at_limit": sum(row.at_limit for row in mine),
        "ball_touches": sum(row.ball_touches for row in mine),
        "hard_touches": sum(row.hard_touches for row in mine),
        "wall_episodes": sum(row.wall_touch_steps > 0 for row in mine),
        "outside_steps": sum(row.outside_steps for row in mine),
        "lost_steps": sum(row.lost_steps for row in mine),
        "p95_max_distance_m": round(float(np.percentile(farthest, 95)), 4) if farthest else 0.0,
    }


def summary_columns(rows: Iterable[EpisodeExposure]) -> dict[str, float]:
    """:func:`run_summary` of the learning episodes and of the trials, as ``<kind>_<field>`` columns."""
    rows = list(rows)
    return {f"{kind}_{name}": value for kind in EPISODE_KINDS for name, value in run_summary(rows, kind).items()}

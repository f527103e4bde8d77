"""Pictures of a learned table: the robot's policy map, Q-value heat maps, tensorboard images, rollout GIFs.

Figures are built on matplotlib's Agg canvas directly (``matplotlib.figure.Figure``; this module never uses
``pyplot``), so nothing here needs a display or changes the process-wide backend.

Conventions of the policy map follow :mod:`sb3_pwcq_envs.go_to_ball`: the picture is the robot's own frame,
0° = straight ahead points up and angles grow counter-clockwise (90° = the robot's left).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.ticker import MaxNLocator
from PIL import Image
from stable_baselines3.common.logger import Figure as LoggedFigure

from sb3_pwcq.grid import gym_action
from sb3_pwcq.learners import load_learner
from sb3_pwcq.tabular import TabularAlgorithm
from sb3_pwcq_envs.actions import ACTION_NVEC, SPEED_VALUES, action_to_command

#: the outputs a figure must not go to: a picture only makes sense as a tensorboard image
NOT_TENSORBOARD = ("stdout", "log", "json", "csv")
UNVISITED_COLOUR = "0.85"
UNVISITED_HATCH = "///"
#: radius (in rings) of the empty centre of an equal-ring policy map
EQUAL_RING_HOLE = 0.6


def _new_figure(width: float, height: float) -> Figure:
    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)  # attach the non-interactive canvas: savefig/draw work without any display
    return figure


def _title(model: TabularAlgorithm, title: str | None, what: str) -> str:
    return f"{title or type(model).__name__}: {what}"


def _unvisited_states(model: TabularAlgorithm) -> np.ndarray:
    """Boolean per state: no action of that row was ever updated (its greedy action is the initial tie-break)."""
    return np.asarray(model.policy.visits).sum(axis=1) == 0


def _policy_map_problem(model: TabularAlgorithm) -> str | None:
    """Why this model cannot have a policy map, or None if it can."""
    grid, codec = model.policy.grid, model.policy.codec
    if len(grid.shape) != 2 or len(grid.edges) != 2:
        return (
            "Policy maps need a 2-D distance × angle grid (a Box observation gridded by edges, as the robot's); "
            f"this model's grid has shape {grid.shape}. Use q_value_heatmap() instead."
        )
    if tuple(int(n) for n in codec.nvec) != ACTION_NVEC:
        return (
            f"Policy maps need the robot's 3 actuators MultiDiscrete{list(ACTION_NVEC)} (speed, direction, "
            f"rotation); this model's actions have {len(codec.nvec)} actuator(s) {codec.nvec.tolist()}. "
            "Use q_value_heatmap() instead."
        )
    return None


def _greedy_commands(model: TabularAlgorithm) -> np.ndarray:
    """``(n_states, 3)`` greedy ``(speed %, direction deg, rotation %)`` of every state of a robot model."""
    greedy = np.asarray(model.policy.row_greedy, dtype=np.int64)
    return action_to_command(model.policy.codec.to_env(greedy))


def policy_map(model: TabularAlgorithm, title: str | None = None, equal_rings: bool = True) -> Figure:
    """The greedy robot policy of every (distance × angle) cell, drawn in the robot's frame.

    Each annular sector is a state cell: its colour is the greedy speed, its arrow the greedy direction of
    translation (robot frame, up = ahead; a dot = standing still), its number the greedy rotation in %
    (counter-clockwise positive; no number = no rotation). Cells never visited are grey and hatched; a
    faded sector is visited but its greedy action was never tried (its value is still the initial one).

    :param model: a trained model whose grid is 2-D (distance edges, then angle edges in degrees) and
        whose actions are the robot's ``MultiDiscrete([6, 24, 9])``
    :param title: name shown in the title (default: the algorithm's class name)
    :param equal_rings: draw every distance ring equally wide (labelled with its edges) so the near cells
        stay readable; False draws the radii to scale
    :return: the figure
    :raises ValueError: if the grid is not 2-D distance × angle or the actions are not the robot's
    """
    problem = _policy_map_problem(model)
    if problem:
        raise ValueError(problem)
    grid = model.policy.grid
    speed, direction, rotation = _greedy_commands(model).T
    visits = np.asarray(model.policy.visits)
    unvisited = _unvisited_states(model)
    greedy_untried = visits[np.arange(grid.n_states), model.policy.row_greedy] == 0
    distance_edges, angle_edges = (np.asarray(e, dtype=np.float64) for e in grid.edges)
    # equal rings start off the centre: the nearest ring would otherwise be a pie too narrow to read
    radii = np.arange(len(distance_edges)) + EQUAL_RING_HOLE if equal_rings else distance_edges
    thetas = np.deg2rad(angle_edges)
    # one entry per state, in the grid's C order (distance outer, angle inner)
    ring, sector = (index.ravel() for index in np.meshgrid(*map(np.arange, grid.shape), indexing="ij"))
    bottom, height = radii[ring], np.diff(radii)[ring]
    width = np.diff(thetas)[sector]
    centre_theta, centre_radius = thetas[sector] + width / 2, bottom + height / 2

    figure = _new_figure(8.0, 7.0)
    axes = figure.add_subplot(projection="polar")
    axes.set_theta_zero_location("N")  # 0° = straight ahead = up
    axes.set_theta_direction(1)  # counter-clockwise positive, as the env's angle
    speed_norm = Normalize(0.0, float(SPEED_VALUES.max()))
    speed_colours = colormaps["viridis"]
    colours = speed_colours(speed_norm(speed))
    colours[greedy_untried, 3] = 0.35

    seen = ~unvisited
    axes.bar(
        centre_theta[seen],
        height[seen],
        width=width[seen],
        bottom=bottom[seen],
        color=colours[seen],
        edgecolor="white",
        linewidth=0.5,
    )
    axes.bar(
        centre_theta[unvisited],
        height[unvisited],
        width=width[unvisited],
        bottom=bottom[unvisited],
        color=UNVISITED_COLOUR,
        hatch=UNVISITED_HATCH,
        edgecolor="white",
        linewidth=0.5,
    )

    moving = seen & (speed > 0)
    # angles="uv" takes (u, v) as screen x/y, so the robot-frame direction only turns by 90° (ahead = up),
    # the same wherever the sector is; in data coordinates it would follow the polar grid instead.
    screen_angle = np.deg2rad(direction[moving] + 90.0)
    axes.quiver(
        centre_theta[moving],
        centre_radius[moving],
        np.cos(screen_angle),
        np.sin(screen_angle),
        angles="uv",
        pivot="middle",
        scale=40,
        width=0.004,
        color="white",
        edgecolor="black",
        linewidth=0.4,
    )
    still = seen & (speed == 0)
    axes.plot(
        centre_theta[still],
        centre_radius[still],
        "o",
        color="white",
        markeredgecolor="black",
        markeredgewidth=0.4,
        markersize=3,
    )
    for state in np.flatnonzero(seen & (rotation != 0)).tolist():
        axes.text(
            centre_theta[state],
            bottom[state] + 0.85 * height[state],
            f"{rotation[state]:+.0f}",
            ha="center",
            va="center",
            fontsize=5.5,
            color="red" if rotation[state] > 0 else "blue",
        )

    axes.set_rlim(0.0, radii[-1])
    axes.plot(0.0, 0.0, marker=(3, 0, 0), markersize=10, color="black")  # the robot, facing ahead
    axes.set_rticks(radii)
    axes.set_yticklabels([f"{edge:g}" for edge in distance_edges], fontsize=7)
    axes.set_rlabel_position(float(angle_edges[0]))  # along the sector boundary behind the robot
    axes.set_xticks(np.deg2rad(np.arange(0, 360, 45)))
    axes.set_xticklabels(["ahead 0°", "45°", "left 90°", "135°", "180°", "-135°", "right -90°", "-45°"])
    axes.grid(alpha=0.3)
    figure.colorbar(
        ScalarMappable(norm=speed_norm, cmap=speed_colours), ax=axes, shrink=0.7, label="greedy speed (% of max)"
    )
    axes.set_title(
        _title(model, title, "greedy policy by ball distance (cm) and angle")
        + "\narrow: direction of translation · number: rotation % (+ = counter-clockwise)"
        + "\nhatched: state never visited · faded: greedy action never tried",
        fontsize=9,
    )
    return figure


def _edge_ticks(axis_ticks: Any, axis_labels: Any, edges: np.ndarray, max_labels: int = 13) -> None:
    """Put ticks on the cell boundaries of an image axis, labelled with the grid's edge values."""
    every = max(1, int(np.ceil(len(edges) / max_labels)))
    positions = np.arange(len(edges)) - 0.5
    axis_ticks(positions[::every])
    axis_labels([f"{edge:g}" for edge in edges[::every]], fontsize=7)


def q_value_heatmap(model: TabularAlgorithm, title: str | None = None) -> Figure:
    """The state value ``max_a Q(s, ·)`` over the grid, and the whole Q-table (states × actions).

    A 2-D grid is drawn as a distance × angle (or first × second dimension) image with the edges on its
    axes; any other grid as one bar per state. Never-visited states are hatched in the state-value panel.

    :param model: any trained tabular model
    :param title: name shown in the title (default: the algorithm's class name)
    :return: the figure
    """
    grid = model.policy.grid
    table = np.asarray(model.q_table)
    state_value = table.max(axis=1)
    unvisited = _unvisited_states(model)
    figure = _new_figure(12.0, 5.0)
    value_axes, table_axes = figure.subplots(1, 2, width_ratios=[1, 1.3])

    if len(grid.shape) == 2:
        image = value_axes.imshow(state_value.reshape(grid.shape), aspect="auto", origin="lower", cmap="magma")
        rows, columns = np.nonzero(unvisited.reshape(grid.shape))
        for row, column in zip(rows.tolist(), columns.tolist(), strict=True):
            value_axes.add_patch(_hatched_cell(column - 0.5, row - 0.5))
        if grid.edges:
            _edge_ticks(value_axes.set_yticks, value_axes.set_yticklabels, grid.edges[0])
            _edge_ticks(value_axes.set_xticks, value_axes.set_xticklabels, grid.edges[1])
            value_axes.set_ylabel("dimension 0 edges (robot: ball distance cm)")
            value_axes.set_xlabel("dimension 1 edges (robot: ball angle deg)")
        else:
            value_axes.set_ylabel("dimension 0 value")
            value_axes.set_xlabel("dimension 1 value")
        figure.colorbar(image, ax=value_axes, label="max_a Q(s, a)")
    else:
        value_axes.bar(np.arange(grid.n_states), state_value, width=0.9, color="tab:blue")
        # a span, not the bar: an unvisited state's bar has the initial value's height, often zero
        for state in np.flatnonzero(unvisited).tolist():
            value_axes.axvspan(
                state - 0.5, state + 0.5, facecolor=UNVISITED_COLOUR, hatch=UNVISITED_HATCH, edgecolor="0.5", lw=0
            )
        value_axes.xaxis.set_major_locator(MaxNLocator(integer=True))
        value_axes.set_xlabel("state cell")
        value_axes.set_ylabel("max_a Q(s, a)")
    value_axes.set_title("state value (hatched: never visited)", fontsize=9)

    image = table_axes.imshow(table, aspect="auto", interpolation="nearest", cmap="magma")
    table_axes.xaxis.set_major_locator(MaxNLocator(integer=True))
    table_axes.yaxis.set_major_locator(MaxNLocator(integer=True))
    table_axes.set_xlabel("action index")
    table_axes.set_ylabel("state cell")
    table_axes.set_title(f"Q-table ({table.shape[0]} states × {table.shape[1]} actions)", fontsize=9)
    figure.colorbar(image, ax=table_axes, label="Q(s, a)")
    figure.suptitle(_title(model, title, "Q-values"))
    return figure


def _hatched_cell(x: float, y: float) -> Rectangle:
    """A grey hatched unit square over an image cell whose lower-left corner is ``(x, y)``."""
    return Rectangle((x, y), 1.0, 1.0, facecolor=UNVISITED_COLOUR, hatch=UNVISITED_HATCH, edgecolor="0.5", lw=0)


def _figures(model: TabularAlgorithm, title: str | None = None) -> dict[str, Figure]:
    """Every picture the model allows, by name; the policy map only when the grid and actions fit it."""
    figures = {}
    if _policy_map_problem(model) is None:
        figures["policy_map"] = policy_map(model, title)
    figures["q_values"] = q_value_heatmap(model, title)
    return figures


def save_pictures(model: TabularAlgorithm, out_dir: str | Path, title: str | None = None) -> list[Path]:
    """Write ``policy_map.png`` (when the grid allows one) and ``q_values.png``.

    :param model: a trained tabular model
    :param out_dir: folder to write into (created if missing)
    :param title: name shown in the titles (default: the algorithm's class name)
    :return: the paths written
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, figure in _figures(model, title).items():
        path = out / f"{name}.png"
        figure.savefig(path, dpi=120)
        paths.append(path)
    return paths


def log_pictures(model: TabularAlgorithm, step: int | None = None) -> None:
    """Record the pictures as tensorboard images (``pictures/<name>``) through the model's SB3 logger, then dump.

    Without a tensorboard output (no ``tensorboard_log``, or before ``learn()``) this records and dumps
    nothing visible, and does not fail.

    :param model: a trained tabular model
    :param step: the step the images are filed under (default: ``model.num_timesteps``)
    """
    for name, figure in _figures(model).items():
        model.logger.record(f"pictures/{name}", LoggedFigure(figure, close=True), exclude=NOT_TENSORBOARD)
    model.logger.dump(model.num_timesteps if step is None else step)


def record_rollout(
    model: TabularAlgorithm,
    env: gym.Env | str,
    path: str | Path,
    max_steps: int = 200,
    fps: int = 25,
    seed: int = 0,
) -> Path:
    """Run one greedy episode and write its frames as an animated GIF.

    :param model: a trained tabular model
    :param env: an env made with ``render_mode="rgb_array"``, or an env id (made so, and closed after)
    :param path: the GIF to write
    :param max_steps: stop after this many steps even if the episode goes on
    :param fps: frames per second of the GIF
    :param seed: seed of the episode's reset
    :return: ``path``
    """
    owns_env = isinstance(env, str)
    if owns_env:
        env = gym.make(env, render_mode="rgb_array")
    if env.render_mode != "rgb_array":
        raise ValueError(f"record_rollout needs an env made with render_mode='rgb_array', got {env.render_mode!r}.")
    try:
        observation, _ = env.reset(seed=seed)
        frames = [Image.fromarray(env.render())]
        for _ in range(max_steps):
            action, _ = model.predict(observation, deterministic=True)
            observation, _, terminated, truncated, _ = env.step(gym_action(action))
            frames.append(Image.fromarray(env.render()))
            if terminated or truncated:
                break
    finally:
        if owns_env:
            env.close()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(
        path, save_all=True, append_images=frames[1:], duration=max(1, round(1000 / fps)), loop=0, optimize=False
    )
    return path


def show(model_path: str, out_dir: str | None = None, video: bool = False, env_id: str | None = None) -> list[Path]:
    """Load a saved model and write its pictures (and optionally a rollout GIF): ``sb3-pwcq show MODEL``.

    :param model_path: the saved ``.zip`` (loaded with the class that saved it)
    :param out_dir: where to write (default: the model's folder)
    :param video: also write ``rollout.gif`` of one greedy episode
    :param env_id: env of the rollout (default: the env the model was trained on)
    :return: the paths written
    """
    model = load_learner(model_path)
    out = Path(out_dir) if out_dir is not None else Path(model_path).resolve().parent
    paths = save_pictures(model, out, model.algorithm_name)
    if video:
        rollout_env = env_id or model.env_id
        if rollout_env is None:
            raise ValueError("The model does not know its env; pass env_id for the rollout.")
        paths.append(record_rollout(model, rollout_env, out / "rollout.gif"))
    return paths

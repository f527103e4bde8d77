"""rl-zoo3 with the five tabular algorithms: ``python -m sb3_pwcq.zoo COMMAND [rl-zoo3's flags]``.

    python -m sb3_pwcq.zoo train --algo pwcqlb --env OmniRobotKickoff-v0 -n 5000 --eval-freq 1000 -tb runs
    python -m sb3_pwcq.zoo train --algo q --env FrozenLake-v1 -optimize --n-trials 20 --n-jobs 1
    python -m sb3_pwcq.zoo enjoy --algo pwcqlb --env OmniRobotKickoff-v0 -f logs -n 1000
    python -m sb3_pwcq.zoo record_video --algo pwcqlb --env OmniRobotKickoff-v0 -f logs -n 400
    python -m sb3_pwcq.zoo plot_train --algo pwcqlb --env OmniRobotGoToBall -f logs -w 10 --figures-dir plots
    python -m sb3_pwcq.zoo all_plots | plot_from_file ...   (rl-zoo3's other plotting scripts)

Needs the optional extra: ``pip install sb3-pwcq[zoo]`` (rl-zoo3 with its plotting dependencies); the
package itself does not. rl-zoo3 (2.9) has no plugin hook — its algorithm table is a plain dict and
``--algo``'s choices are fixed when its parser is built — so :func:`register` fills rl-zoo3's tables in
place before any of its commands runs, and every command here is rl-zoo3's own, with its flags:

- ``rl_zoo3.utils.ALGOS``: ``q``, ``qhat``, ``qlb``, ``pwcq``, ``pwcqlb`` (the names of ``sb3-pwcq``), each a
  :class:`ZooAlgorithm` that builds and loads the class itself (a saved model is an ordinary sb3-pwcq model:
  ``sb3_pwcq.load_model`` reads it without rl-zoo3);
- ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``: a :class:`Sampler` per algorithm
  for ``-optimize`` (and ``--trial-id``);
- ``rl_zoo3.train.ExperimentManager``: :class:`ZooExperimentManager`, whose only change is the default
  ``--conf-file`` of our algorithms, ``sb3_pwcq/zoo_hyperparams/ALGO.yml`` (both robot ids, FrozenLake-v1,
  Taxi, CliffWalking, and a ``default`` entry); give ``-conf`` to use your own file.

What the adapter does between rl-zoo3 and the constructor:

- rl-zoo3 turns a YAML ``learning_rate: 0.1`` into ``ConstantSchedule(0.1)`` and ``lin_0.1`` into its own
  ``SimpleLinearSchedule``; :func:`plain_learning_rate` turns them back into the float (validated as such,
  no schedule call per step) and into SB3's ``LinearSchedule(0.1, 0, 1)`` (the same values), so the saved
  model holds nothing of rl-zoo3's and loads where rl-zoo3 is not installed.
- ``demo_episodes: N`` (with ``demo_controller``, ``demo_reset_options`` — default: the env preset's
  ``[demonstrations]`` — and ``demo_seed`` — default: the run's seed, else 0) records N episodes of that
  controller on a fresh instance of the training env and hands them to the constructor
  (``demonstrations=``): the first ``learn()`` replays them before its first on-line step, as ``sb3-pwcq
  train`` does. The robot's YAML asks for the paper's 60. A recording is made once per process and
  configuration (an ``-optimize`` study reuses it). ``demonstrations: FILE.npz`` (the constructor's own
  argument) replays a saved recording instead.

Additions of ours, stripped before rl-zoo3 parses the rest: ``train --space FILE.toml`` (the search space
of ``-optimize``, a ``[tune.space]`` table as for ``sb3-pwcq tune``); ``plot_train`` / ``all_plots`` /
``plot_from_file --figures-dir DIR`` (draw with matplotlib's Agg backend and write every figure to
``DIR/NAME.png`` instead of showing it). ``enjoy`` adds ``--no-render`` for an env that cannot draw in a
window (the robot renders ``rgb_array`` only; ``record_video`` uses that).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import re
import runpy
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

import gymnasium as gym
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

import sb3_pwcq_envs  # noqa: F401  (registers the robot ids before rl-zoo3 looks them up)
from sb3_pwcq.builder import make_controller
from sb3_pwcq.demonstrations import Demonstrations, collect_demonstrations
from sb3_pwcq.extras import require_extra_at_import
from sb3_pwcq.learners import LEARNERS, TABULAR
from sb3_pwcq.presets import load_preset
from sb3_pwcq.tabular import TabularAlgorithm
from sb3_pwcq.tuned import hyperparams_file

# before rl-zoo3's import: without the extra, one line naming it (exit status 2 as a command), not a traceback
require_extra_at_import("zoo", __name__, "sb3_pwcq.zoo")
import rl_zoo3  # noqa: E402, F401  (applies rl-zoo3's gymnasium patches first, as its own scripts do)
from rl_zoo3 import exp_manager as _exp_manager  # noqa: E402
from rl_zoo3 import hyperparams_opt as _hyperparams_opt  # noqa: E402
from rl_zoo3 import utils as _zoo_utils  # noqa: E402

#: hyperparameter keys that sb3_pwcq.zoo consumes itself (the supervised phase); the rest go to the constructor
DEMO_KEYS = ("demo_episodes", "demo_controller", "demo_reset_options", "demo_seed")
#: the commands: rl-zoo3's scripts (``record_video`` is a module without a function: it runs as ``__main__``)
COMMANDS = ("train", "enjoy", "record_video", "plot_train", "all_plots", "plot_from_file")
PLOT_COMMANDS = ("plot_train", "all_plots", "plot_from_file")
#: the generic ``-optimize`` space (envs without a preset ``[tune.space]``), in ``[tune.space]`` form
GENERIC_SPACE: dict[str, dict[str, Any]] = {
    "learning_rate": {"low": 0.05, "high": 1.0, "log": True},
    "visit_decay": {"choices": [0.0, 0.5, 0.8]},
    "gamma": {"choices": [0.9, 0.95, 0.99, 0.995]},
    "exploration_initial_eps": {"low": 0.1, "high": 1.0},
    "exploration_final_eps": {"low": 0.0, "high": 0.2},
    "exploration_fraction": {"low": 0.05, "high": 1.0},
}
#: hyperparameters ``QHat`` ignores (its rule has no step size), left out of its search space
NO_STEP_SIZE = frozenset({"learning_rate", "visit_decay"})

_recordings: dict[str, Demonstrations] = {}


# ----------------------------------------------------------------------------- the learning rate
def plain_learning_rate(value: Any) -> Any:
    """``learning_rate`` as the constructor should see it, from what rl-zoo3 made of the YAML.

    ``ConstantSchedule(x)`` (and SB3's ``FloatSchedule`` around one, or around a number) becomes the float
    ``x``; rl-zoo3's ``SimpleLinearSchedule(x)`` (``lin_x``: ``progress_remaining · x``) becomes SB3's
    ``LinearSchedule(x, 0.0, 1.0)``, the same values from a class that loads without rl-zoo3. Anything else
    (a float, another schedule) is returned as it is.
    """
    if isinstance(value, FloatSchedule):
        return plain_learning_rate(value.value_schedule)
    if isinstance(value, ConstantSchedule):
        return float(value.val)
    if isinstance(value, _zoo_utils.SimpleLinearSchedule):
        return LinearSchedule(value.initial_value, 0.0, 1.0)
    return value


# ----------------------------------------------------------------------------- the supervised phase
def _env_spec(env: Any) -> gym.envs.registration.EnvSpec | None:
    """The registration spec of a (Vec)Env's first env, or None."""
    try:
        spec = env.get_attr("spec", indices=[0])[0] if hasattr(env, "get_attr") else env.spec
    except AttributeError:
        return None
    return spec


def record_demonstrations(
    env: Any,
    n_episodes: int,
    controller: str | None = None,
    reset_options: dict[str, Any] | None = None,
    seed: int = 0,
) -> Demonstrations:
    """``n_episodes`` of ``controller`` (a class of :mod:`sb3_pwcq_envs`; default: the env preset's) on a fresh
    instance of ``env``'s registered env (same id and keyword arguments, no rendering).

    Cached per process: the same configuration returns the same recording without driving the env again.

    :param env: the training env (a VecEnv or an env) whose registration spec is recorded on
    :param n_episodes: episodes to record (≥ 1)
    :param controller: class name in :mod:`sb3_pwcq_envs`, e.g. ``"SuboptimalController"``
    :param reset_options: passed to every ``reset`` (default: the preset's, e.g. ``{"ball_within_cm": 400}``)
    :param seed: seeds the recording's first reset
    """
    spec = _env_spec(env)
    if spec is None:
        raise ValueError("demo_episodes needs a registered env (gym.make id) to record on.")
    preset = load_preset(spec.id)
    controller = controller or preset.demonstration_controller
    if controller is None:
        raise ValueError(
            f"demo_episodes: {spec.id} has no demonstration controller in a preset; give demo_controller "
            "(a class of sb3_pwcq_envs) or demonstrations: FILE.npz."
        )
    if reset_options is None:
        reset_options = preset.demonstration_reset_options
    env_kwargs = {key: value for key, value in spec.kwargs.items() if key != "render_mode"}
    key = json.dumps([spec.id, env_kwargs, controller, reset_options, n_episodes, seed], sort_keys=True, default=repr)
    if key not in _recordings:
        recording_env = gym.make(spec.id, **env_kwargs)
        try:
            expert = make_controller(controller, recording_env)
            _recordings[key] = collect_demonstrations(
                recording_env, expert, n_episodes, seed=seed, reset_options=reset_options
            )
        finally:
            recording_env.close()
    return _recordings[key]


# ----------------------------------------------------------------------------- rl-zoo3's ALGOS entry
class ZooAlgorithm:
    """What rl-zoo3's ``ALGOS`` table holds for one of our algorithms: called as the class (it returns an
    instance of the class itself) and loaded as the class; every other attribute is the class's.

    Between rl-zoo3 and the constructor it turns rl-zoo3's learning-rate schedule objects back into plain
    values (:func:`plain_learning_rate`) and records the supervised phase's demonstrations (``demo_*`` keys,
    see :func:`record_demonstrations`).
    """

    def __init__(self, algorithm_class: type[TabularAlgorithm]) -> None:
        self.algorithm_class = algorithm_class
        self.__name__ = algorithm_class.__name__
        self.__qualname__ = algorithm_class.__qualname__
        self.__doc__ = algorithm_class.__doc__

    def __call__(self, env: Any = None, **kwargs: Any) -> TabularAlgorithm:
        """Build the model as rl-zoo3 asks (``env=``, ``seed=``, ``tensorboard_log=``, ... and the YAML's keys)."""
        demo = {key: kwargs.pop(key) for key in DEMO_KEYS if key in kwargs}
        if "learning_rate" in kwargs:
            kwargs["learning_rate"] = plain_learning_rate(kwargs["learning_rate"])
        n_episodes = demo.get("demo_episodes") or 0
        if not isinstance(n_episodes, int) or isinstance(n_episodes, bool) or n_episodes < 0:
            raise ValueError(f"demo_episodes={n_episodes!r} must be an int ≥ 0 (0: no supervised phase).")
        if n_episodes and kwargs.get("demonstrations") is not None:
            raise ValueError("Give demo_episodes (record a demonstration) or demonstrations (a recording), not both.")
        if n_episodes:
            seed = demo.get("demo_seed")
            kwargs["demonstrations"] = record_demonstrations(
                env,
                n_episodes,
                demo.get("demo_controller"),
                demo.get("demo_reset_options"),
                seed=int(seed if seed is not None else kwargs.get("seed") or 0),
            )
        return self.algorithm_class(env=env, **kwargs)

    def load(self, path: Any, env: Any = None, **kwargs: Any) -> TabularAlgorithm:
        """``algorithm_class.load``, without the keys of the supervised phase (a loaded model has had it)."""
        for key in (*DEMO_KEYS, "demonstrations"):
            kwargs.pop(key, None)
        if "learning_rate" in kwargs:
            kwargs["learning_rate"] = plain_learning_rate(kwargs["learning_rate"])
        custom_objects = kwargs.get("custom_objects")
        if custom_objects and "learning_rate" in custom_objects:
            custom_objects["learning_rate"] = plain_learning_rate(custom_objects["learning_rate"])
        return self.algorithm_class.load(path, env=env, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name == "algorithm_class":  # not set yet (copy, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.algorithm_class, name)

    def __repr__(self) -> str:
        return f"ZooAlgorithm({self.algorithm_class.__name__})"


# ----------------------------------------------------------------------------- Optuna samplers
class Sampler:
    """rl-zoo3's sampler of one algorithm for ``-optimize``: ``sampler(trial, n_actions, n_envs, additional_args)``
    draws each dimension of the space (see :mod:`sb3_pwcq.tune` for the ``[tune.space]`` format) and returns
    the hyperparameters; :meth:`convert` turns a finished trial's ``params`` into the same hyperparameters
    (rl-zoo3's ``HYPERPARAMS_CONVERTER``, for ``--trial-id``)."""

    def __init__(self, algo: str, dimensions: Sequence[Any]) -> None:
        self.algo = algo
        self.dimensions = [d for d in dimensions if not (algo == "qhat" and d.name in NO_STEP_SIZE)]

    def __call__(self, trial: Any, n_actions: int, n_envs: int, additional_args: dict[str, Any]) -> dict[str, Any]:
        return {dimension.name: dimension.suggest(trial) for dimension in self.dimensions}

    def convert(self, params: dict[str, Any]) -> dict[str, Any]:
        by_name = {dimension.name: dimension for dimension in self.dimensions}
        return {key: by_name[key].decode(value) if key in by_name else value for key, value in params.items()}


def search_space(env_id: str | None, path: str | Path | None = None) -> list[Any]:
    """The ``-optimize`` space: ``path``'s ``[tune.space]`` if given, else the env preset's (the robot's, as
    ``sb3-pwcq tune`` searches it), else :data:`GENERIC_SPACE`."""
    from sb3_pwcq.tune import UsageError, hyperparameter_names, parse_space, read_space

    if path is not None:
        dimensions, where = read_space(env_id or "", Path(path))
        known = set(hyperparameter_names("pwcqlb"))  # the five take the same hyperparameters
        unknown = sorted(d.name for d in dimensions if d.name not in known)
        if unknown:
            raise UsageError(f"{where}: {', '.join(unknown)}: not hyperparameters; choose among {sorted(known)}.")
        return dimensions
    if env_id is not None and load_preset(env_id).source is not None:
        with contextlib.suppress(UsageError):  # a preset without [tune.space]: the generic space
            return read_space(env_id, None)[0]
    return parse_space(GENERIC_SPACE, "sb3_pwcq.zoo.GENERIC_SPACE")


def register_samplers(env_id: str | None = None, space: str | Path | None = None) -> None:
    """Put a :class:`Sampler` (and its converter) for each of our algorithms into rl-zoo3's tables."""
    dimensions = search_space(env_id, space)
    for algo in TABULAR:
        sampler = Sampler(algo, dimensions)
        _hyperparams_opt.HYPERPARAMS_SAMPLER[algo] = sampler
        _hyperparams_opt.HYPERPARAMS_CONVERTER[algo] = sampler.convert


# ----------------------------------------------------------------------------- the experiment manager
class ZooExperimentManager(_exp_manager.ExperimentManager):
    """rl-zoo3's ``ExperimentManager`` with our YAML as the default ``--conf-file`` of our algorithms, and the
    ``-optimize`` samplers bound to the run's env (its preset's search space)."""

    #: ``train --space FILE.toml``: the search space of ``-optimize`` (None: the env's preset's, or generic)
    space: str | None = None

    def __init__(self, args: argparse.Namespace, algo: str, env_id: str, *rest: Any, **kwargs: Any) -> None:
        if algo in TABULAR:
            if not kwargs.get("config"):
                kwargs["config"] = str(hyperparams_file(algo))
            if getattr(args, "optimize_hyperparameters", False) or getattr(args, "trial_id", None) is not None:
                register_samplers(env_id, self.space)
        super().__init__(args, algo, env_id, *rest, **kwargs)


def register(env_id: str | None = None, space: str | Path | None = None) -> None:
    """Make rl-zoo3 know our five algorithms (and ``pwc_dqn`` / ``pwc_qrdqn``): its ``ALGOS`` table, its
    samplers and converters, and its ``train`` script's experiment manager (our YAML by default). Idempotent;
    call it before rl-zoo3 builds a parser (``python -m sb3_pwcq.zoo`` does).

    :param env_id: binds the samplers' search space to this env's preset (the manager rebinds it per run)
    :param space: a TOML file with a ``[tune.space]`` table, the search space of ``-optimize``
    """
    train_module = importlib.import_module("rl_zoo3.train")
    for name, learner in LEARNERS.items():  # the same dict rl-zoo3's modules imported
        if learner.tabular:
            _zoo_utils.ALGOS[name] = ZooAlgorithm(learner.algorithm_class())
        elif learner.class_path.startswith("sb3_pwcq."):  # ours; rl-zoo3 has SB3's own under their names
            _zoo_utils.ALGOS[name] = learner.algorithm_class()
    register_samplers(env_id, space)
    ZooExperimentManager.space = None if space is None else str(space)
    train_module.ExperimentManager = ZooExperimentManager
    with contextlib.suppress(ImportError):  # PWC-QR-DQN, with sb3-contrib (rl-zoo3's dependency)
        from sb3_pwcq.deep import PWCQRDQN

        _zoo_utils.ALGOS["pwc_qrdqn"] = PWCQRDQN


# ----------------------------------------------------------------------------- the commands
def _pop_option(argv: list[str], name: str) -> str | None:
    """Remove ``name VALUE`` (or ``name=VALUE``) from ``argv``; return VALUE (the last one given)."""
    value = None
    index = 0
    while index < len(argv):
        if argv[index] == name:
            if index + 1 >= len(argv):
                _usage_error(f"{name} needs a value.")
            value = argv[index + 1]
            del argv[index : index + 2]
        elif argv[index].startswith(name + "="):
            value = argv[index].split("=", 1)[1]
            del argv[index]
        else:
            index += 1
    return value


def _usage_error(message: str) -> NoReturn:
    """One line on stderr and exit status 2, as argparse (and ``sb3-pwcq``) answer a usage mistake."""
    print(f"python -m sb3_pwcq.zoo: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _renders_to_window(env_id: str) -> bool:
    """Whether the registered env offers ``render_mode="human"`` (unknown: assume it does)."""
    try:
        creator = gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point)
    except Exception:
        return True
    modes = getattr(creator, "metadata", {}).get("render_modes")
    return modes is None or "human" in modes


def _enjoy_arguments(argv: list[str]) -> list[str]:
    """``enjoy``'s arguments, with ``--no-render`` added for an env that cannot draw in a window."""
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--no-render", action="store_true")
    known, _ = parser.parse_known_args(argv)
    if not known.no_render and not _renders_to_window(known.env):
        print(f"sb3_pwcq.zoo: {known.env} cannot render to a window: adding --no-render (record_video records it).")
        return [*argv, "--no-render"]
    return argv


@contextlib.contextmanager
def _argv(argv: list[str]) -> Iterator[None]:
    saved = sys.argv
    sys.argv = argv
    try:
        yield
    finally:
        sys.argv = saved


def _figure_name(label: str, number: int, taken: set[str]) -> str:
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", label).strip("_") or f"figure_{number}"
    while name in taken:
        name = f"{name}_{number}"
    taken.add(name)
    return name


def _run_plot(script: Callable[[], None], figures_dir: str | None) -> list[Path]:
    """Run one of rl-zoo3's plotting scripts; with ``figures_dir``, on the Agg backend, writing every figure."""
    if figures_dir is None:
        script()
        return []
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib import pyplot as plt

    plt.close("all")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*non-interactive.*")
        script()
    out = Path(figures_dir)
    out.mkdir(parents=True, exist_ok=True)
    written, taken = [], set()
    for number in plt.get_fignums():
        figure = plt.figure(number)
        path = out / f"{_figure_name(str(figure.get_label()), number, taken)}.png"
        figure.savefig(path, dpi=100)
        written.append(path)
        print(f"Saved {path}")
    plt.close("all")
    return written


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m sb3_pwcq.zoo COMMAND ...``: register our algorithms, then run rl-zoo3's COMMAND."""
    from sb3_pwcq.tune import UsageError

    argv = list(sys.argv[1:] if argv is None else argv)
    usage = f"usage: python -m sb3_pwcq.zoo {{{','.join(COMMANDS)}}} [rl-zoo3's options]"
    if not argv or argv[0] in ("-h", "--help"):
        print(f"{usage}\n\n{__doc__}")
        return
    if argv[0] not in COMMANDS:
        print(usage, file=sys.stderr)
        _usage_error(f"unknown command {argv[0]!r}; choose one of {', '.join(COMMANDS)}.")
    command, rest = argv[0], argv[1:]
    prog = f"python -m sb3_pwcq.zoo {command}"
    space = _pop_option(rest, "--space") if command == "train" else None
    figures_dir = _pop_option(rest, "--figures-dir") if command in PLOT_COMMANDS else None
    try:
        register(space=space)
    except UsageError as error:
        _usage_error(str(error))
    if command == "enjoy":
        rest = _enjoy_arguments(rest)
    with _argv([prog, *rest]):
        if command == "train":
            from rl_zoo3.train import train

            train()
        elif command == "enjoy":
            from rl_zoo3.enjoy import enjoy

            enjoy()
        elif command == "record_video":
            runpy.run_module("rl_zoo3.record_video", run_name="__main__")
        else:
            plots = importlib.import_module("rl_zoo3.plots")
            _run_plot(getattr(plots, command), figures_dir)


if __name__ == "__main__":
    main()

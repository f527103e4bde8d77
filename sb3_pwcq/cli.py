"""``sb3-pwcq``: train (the two-phase experiment), evaluate, show, export, reproduce and tune.

    sb3-pwcq train --algo pwcqlb --env OmniRobotKickoff-v0 --demo-episodes 60 --episodes 150 \\
                   --exploit-every 5 --seed 0 --out results/pwcqlb-s0
    sb3-pwcq train --resume results/pwcqlb-s0  # after a stop (Ctrl-C, SIGTERM, the robot's e-stop)
    sb3-pwcq train --algo sac_demos --env OmniRobotKickoffContinuous-v0 --out results/sac_demos-s0
    sb3-pwcq compare results/pwcqlb-s0 results/sac_demos-s0 [--figure compare.png]
    sb3-pwcq evaluate results/pwcqlb-s0/model.zip --episodes 20
    sb3-pwcq show results/pwcqlb-s0/model.zip [--video]
    sb3-pwcq export results/pwcqlb-s0/model.zip [--out policy.npz]
    sb3-pwcq reproduce [--backend ray] [--seeds 0 1 ... 19] ...
    sb3-pwcq tune [--algo pwcqlb] [--trials 50] [--workers 2] [--out results/tune] ...

Every command first checks what the user typed, then works. A mistake (an unknown env id, a ``--set`` key
that is not a hyperparameter of the algorithm, a value of the wrong type or range, a count out of range,
a model that does not exist, an ``--out`` that cannot be written, ...) is answered before any work starts
with one line on stderr, ``sb3-pwcq train: error: ...``, naming the bad value and the fix, and exit
status 2. A bug in sb3-pwcq itself still shows its traceback. If writing the outputs fails after training,
the model and the trials are saved to a fresh temporary folder, which the message names.

Success is the env's word for it (``info["is_success"]``, see :func:`sb3_pwcq.protocol.episode_success`);
where the env does not say, the success column says "unknown".
"""

from __future__ import annotations

import argparse
import collections.abc
import contextlib
import difflib
import importlib
import importlib.util
import json
import math
import os
import signal
import statistics
import sys
import tempfile
import types
import typing
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from sb3_pwcq.exposure import summary_line as exposure_summary_line
from sb3_pwcq.extras import missing_extra_message, require_extra
from sb3_pwcq.learners import DEEP, LEARNERS, learner_class  # the list imports no torch: parsing needs none
from sb3_pwcq.usage import OneLineParser, UsageError, one_line

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

    from sb3_pwcq.demonstrations import Demonstrations
    from sb3_pwcq.experiment import TwoPhaseConfig, TwoPhaseResult
    from sb3_pwcq.tabular import TabularAlgorithm

console = Console()

CHECKPOINT_FOLDER = "checkpoint"  #: ``train`` writes its checkpoints into OUT/checkpoint (:mod:`sb3_pwcq.checkpoints`)
#: ``train``'s options that define a run: ``--resume`` takes them from the run instead
RUN_OPTIONS = (
    "algo",
    "env",
    "seed",
    "out",
    "overrides",
    "env_kwargs",
    "demo_episodes",
    "demos",
    "episodes",
    "exploit_every",
    "preset",
)
#: the shipped preset a new robot's own starts as a copy of
SHIPPED_PRESET = "sb3_pwcq/presets/omni_robot.toml"
MAX_SEED = 2**32 - 1  #: SB3 seeds numpy's legacy generator, which takes seeds in [0, 2**32)
#: constructor parameters that ``--set`` does not take, and what sets them instead (None: nothing)
#: what making an env or a model raises on the user's choices (gymnasium checks some with ``assert``, and an
#: env may look a bad keyword value up in a table); gymnasium's own ``Error`` is added when imported
ENV_CHECK_ERRORS: tuple[type[Exception], ...] = (ValueError, TypeError, LookupError, AssertionError)


def shown(value: Any) -> str:
    """A ``--set`` value as the user typed it: a string bare, anything else as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


# ----------------------------------------------------------------------------- argument types
def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with a JSON value (``0.2``, ``[1, 2, 1]``, ``null``); a bare word stays a string."""
    key, separator, value = text.partition("=")
    if not separator or not key:
        raise argparse.ArgumentTypeError(f"expects KEY=VALUE, e.g. learning_rate=0.2, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def parse_json_object(text: str) -> dict[str, Any]:
    """A JSON object (the keyword arguments of ``gym.make``)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(
            f"expects a JSON object, e.g. '{{\"is_slippery\": false}}', got {text!r} ({error.msg})"
        ) from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expects a JSON object, e.g. '{{\"is_slippery\": false}}', got {text!r}")
    return value


def integer_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer ``>= minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expects an integer ≥ {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is out of range: use an integer ≥ {minimum}")
        return value

    return parse


def parse_seed(text: str) -> int:
    """An argparse type: a seed in ``[0, 2**32 - 1]``."""
    value = integer_at_least(0)(text)
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"{value} is out of range: use an integer in [0, {MAX_SEED}]")
    return value


# ----------------------------------------------------------------------------- the parser
def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="sb3-pwcq", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser("train", help="demonstrations, supervised phase, on-line learning with trials")
    train.add_argument(
        "--algo", default="pwcqlb", choices=list(LEARNERS), help="a tabular algorithm or a deep learner of SB3's"
    )
    train.add_argument("--env", default="OmniRobotKickoff-v0", help="registered gymnasium id")
    train.add_argument(
        "--demo-episodes",
        type=integer_at_least(0),
        help="demonstration episodes (0: none; default 60 for the learners that use a recording, else 0)",
    )
    train.add_argument("--demos", type=Path, help="reuse a recording (.npz) instead of recording one")
    train.add_argument("--episodes", type=integer_at_least(1), default=150, help="on-line learning episodes")
    train.add_argument(
        "--exploit-every", type=integer_at_least(1), default=5, help="learning episodes between exploitation trials"
    )
    train.add_argument("--seed", type=parse_seed, default=0)
    train.add_argument("--out", type=Path, help="output folder (required unless --resume)")
    train.add_argument(
        "--resume",
        type=Path,
        metavar="OUT",
        help="continue the stopped run in OUT from its last checkpoint (its options are the run's own)",
    )
    train.add_argument(
        "--set",
        dest="overrides",
        type=parse_override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a preset (tabular) or tuned (deep) hyperparameter (JSON value), e.g. --set "
        "learning_rate=0.2; repeatable",
    )
    train.add_argument("--env-kwargs", type=parse_json_object, default={}, help="JSON, e.g. '{\"is_slippery\": false}'")
    train.add_argument(
        "--preset",
        type=Path,
        metavar="FILE",
        help=f"the env's preset (TOML, the tables of {SHIPPED_PRESET}) instead of the shipped one: a robot of your own",
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")

    evaluate = commands.add_parser("evaluate", help="greedy episodes of a saved model")
    evaluate.add_argument("model", type=Path)
    evaluate.add_argument("--episodes", type=integer_at_least(1), default=20)
    evaluate.add_argument("--env", help="env id (default: the one the model was trained on)")
    evaluate.add_argument("--seed", type=parse_seed, default=0)
    evaluate.add_argument("--env-kwargs", type=parse_json_object, default={}, help="JSON, as given to train")

    show = commands.add_parser("show", help="policy map and Q-value pictures of a saved model")
    show.add_argument("model", type=Path)
    show.add_argument("--out", type=Path, help="output folder (default: the model's)")
    show.add_argument("--video", action="store_true", help="also a short greedy rollout as a GIF")
    show.add_argument("--env", help="env id for the rollout (default: the one the model was trained on)")
    export = commands.add_parser("export", help="the greedy policy as a .npz that runs with numpy alone (no torch)")
    export.add_argument("model", type=Path)
    export.add_argument(
        "--out", type=Path, help="the policy file, or a folder for its policy.npz (default: the model's folder)"
    )
    compare = commands.add_parser("compare", help="runs of train side by side: steps, timeouts, exposure, intervals")
    compare.add_argument("runs", type=Path, nargs="+", metavar="OUT", help="output folders of sb3-pwcq train")
    compare.add_argument("--figure", type=Path, help="the figure's file (default: compare.png in the first OUT)")
    compare.add_argument("--late-episode", type=integer_at_least(0), default=50, help="trials after it are late")
    reproduce = commands.add_parser(
        "reproduce", add_help=False, help="the Figure 2 grid (sb3-pwcq reproduce --help for its options)"
    )
    reproduce.add_argument("arguments", nargs=argparse.REMAINDER)
    tune = commands.add_parser(
        "tune", add_help=False, help="search hyperparameters with Optuna (sb3-pwcq tune --help for its options)"
    )
    tune.add_argument("arguments", nargs=argparse.REMAINDER)
    for name, subparser in commands.choices.items():
        subparser.set_defaults(parser=subparser, command=name)
    return parser


# ----------------------------------------------------------------------------- checks shared by the commands
def close_env_ids(name: str) -> list[str]:
    """Up to three registered ids closest to ``name`` (case-insensitive)."""
    import gymnasium as gym

    by_lower = {env_id.lower(): env_id for env_id in gym.registry}
    return [by_lower[match] for match in difflib.get_close_matches(name.lower(), list(by_lower), n=3, cutoff=0.6)]


def check_env_id(env_id: str, option: str) -> str:
    """``env_id`` if gymnasium knows it; ``module:Id`` imports ``module`` first, as ``gym.make`` does."""
    import gymnasium as gym

    import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)

    module, _, name = env_id.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except (ImportError, ValueError, TypeError) as error:
            raise UsageError(f"{option} {env_id}: cannot import {module!r} ({error}).") from None
    if name in gym.registry:
        return env_id
    close = close_env_ids(name)
    hint = (
        f"the closest registered ids: {', '.join(close)}"
        if close
        else "`python -c 'import gymnasium, sb3_pwcq; gymnasium.pprint_registry()'` lists the registered ids"
    )
    raise UsageError(f"{option} {env_id!r} is not a registered gymnasium env id; {hint}.")


def env_check_errors() -> tuple[type[Exception], ...]:
    """:data:`ENV_CHECK_ERRORS` and gymnasium's ``Error``."""
    import gymnasium as gym

    return (*ENV_CHECK_ERRORS, gym.error.Error)


def error_text(error: Exception) -> str:
    """An exception's message, with its kind where the message alone says little (``KeyError: '5x5'``)."""
    if isinstance(error, ValueError | TypeError) and str(error):
        return str(error)
    return f"{type(error).__name__}: {error}" if str(error) else type(error).__name__


def env_creator(env_id: str) -> Any:
    """The class (or function) a registered id makes."""
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    entry_point = gym.spec(env_id.rpartition(":")[2]).entry_point
    if not isinstance(entry_point, str):
        return entry_point
    with native_output_silenced():  # importing the robot's module imports pybullet, which prints a banner
        return load_env_creator(entry_point)


def unknown_key_message(key: str, valid: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=1)
    return (f"did you mean {close[0]}? " if close else "") + f"valid keys: {', '.join(valid)}"


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """``--env-kwargs``: keys the env (or ``gym.make``) takes; for the robot, values of its annotated types.

    Other envs' annotations are not always exact (FrozenLake takes ``map_name=None``), so their values are
    left to their constructor, which :func:`check_run` runs; only ``gym.make``'s own keywords and gymnasium's
    ``render_mode`` (a string or None) are checked for every env.
    """
    import gymnasium as gym

    from sb3_pwcq.builder import keyword_parameters, type_hints

    if not env_kwargs:
        return
    creator = env_creator(env_id)
    target = creator.__init__ if isinstance(creator, type) else creator
    names, takes_any = keyword_parameters(target)
    valid = [*names, *(n for n in keyword_parameters(gym.make)[0] if n != "id")]
    hints = {**type_hints(target)} if creator.__module__.startswith("sb3_pwcq_envs") else {}
    hints.update({**type_hints(gym.make), "render_mode": str | None})
    for key, value in env_kwargs.items():
        if not takes_any and key not in valid:
            raise UsageError(f"--env-kwargs: {env_id} takes no {key!r}; {unknown_key_message(key, valid)}.")
        problem = value_problem(value, hints[key]) if key in hints else None
        if problem:
            raise UsageError(f"--env-kwargs {key}={shown(value)}: {problem}.")


def check_out_dir(path: Path, option: str = "--out") -> None:
    """Refuse an output folder that cannot be created or written, before any work: create it (as the run
    will) and write a probe file into it; on failure, remove the folders this created."""
    created: list[Path] = []
    try:
        created = [p for p in (path, *path.parents) if not p.exists()]
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path, prefix=".sb3-pwcq-probe-"):
            pass
    except (OSError, ValueError) as error:
        for folder in created:
            with contextlib.suppress(OSError, ValueError):
                folder.rmdir()
        reason = error.strerror if isinstance(error, OSError) and error.strerror else error
        if isinstance(error, OSError) and error.filename is not None:
            reason = f"{reason}: {error.filename}"
        raise UsageError(f"{option} {path} cannot be written ({reason}); choose a folder you can write to.") from None


def check_model_path(path: Path) -> Path:
    """The saved model's file: ``path``, or ``path.zip`` as SB3 would try; never a ``.zip.zip``."""
    try:
        if path.is_file():
            return path
        with_zip = path.with_name(path.name + ".zip") if path.name else path
        if path.suffix != ".zip" and with_zip.is_file():
            return with_zip
        inside, is_dir = path / "model.zip", path.is_dir()
        if is_dir and inside.is_file():
            raise UsageError(f"model {path} is a folder, not a saved model; did you mean {inside}?")
    except (OSError, ValueError) as error:
        raise UsageError(f"model {path} cannot be read ({error}).") from None
    what = "is a folder, not a saved model" if is_dir else "does not exist"
    raise UsageError(f"model {path} {what}; give the model.zip that train wrote.")


def load_checked_model(path: Path) -> TabularAlgorithm:
    """The model saved at ``path`` (a file :func:`check_model_path` found): a tabular or a deep learner's."""
    from sb3_pwcq.learners import load_learner

    try:
        with native_output_silenced():
            return load_learner(path, device="cpu")
    except (ValueError, OSError, KeyError) as error:
        raise UsageError(f"model {path} cannot be loaded: {error}") from None


@contextlib.contextmanager
def native_output_silenced() -> Iterator[None]:
    """Silence what C extensions print on file descriptors 1 and 2 (pybullet's banner on import), so that an
    error found while checking is the only line on stderr."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
    except (OSError, ValueError):  # no such descriptors (a daemon) or closed streams: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            yield
    finally:
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)


def check_run(config: TwoPhaseConfig, demonstrations: Demonstrations | None = None) -> tuple[float, float] | None:
    """The env's and the constructor's own validation of a run (:func:`sb3_pwcq.builder.check_config`, whose
    answer it returns).

    :raises UsageError: what making the env or the model raised on the user's choices
    """
    from sb3_pwcq.builder import check_config

    try:
        with native_output_silenced():
            return check_config(config, demonstrations)
    except env_check_errors() as error:
        name = learner_class(config.algo).__name__
        text = error_text(error).removeprefix(f"{name}: ")  # the constructor's messages may start so
        with_kwargs = f" with --env-kwargs {json.dumps(config.env_kwargs)}" if config.env_kwargs else ""
        raise UsageError(f"{name} on {config.env_id}{with_kwargs}: {text}") from None


def make_checked_vec_env(env_id: str, env_kwargs: dict[str, Any], seed: int, model: TabularAlgorithm) -> VecEnv:
    """A one-env VecEnv of ``env_id`` whose spaces are the model's.

    :raises UsageError: if the env cannot be made so, or its spaces are not the model's
    """
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    learner = getattr(model, "sb3_pwcq_learner", None)

    def make() -> gym.Env:
        if learner is None:
            return gym.make(env_id, **env_kwargs)
        from sb3_pwcq.builder import make_env

        return make_env(LEARNERS[learner], env_id, env_kwargs)  # the wrappers it learned through

    try:
        with native_output_silenced():
            venv = make_vec_env(make, n_envs=1, seed=seed)
    except env_check_errors() as error:
        with_kwargs = f" with --env-kwargs {json.dumps(env_kwargs)}" if env_kwargs else ""
        raise UsageError(f"{env_id}{with_kwargs}: {error_text(error)}") from None
    for kind in ("observation_space", "action_space"):
        ours, theirs = getattr(model, kind), getattr(venv, kind)
        if ours != theirs:
            venv.close()
            raise UsageError(f"the model's {kind} is {ours}, {env_id}'s is {theirs}: pass the --env it was trained on.")
    return venv


# ----------------------------------------------------------------------------- --set values
def value_problem(value: Any, hint: Any) -> str | None:
    """What is wrong with a JSON ``value`` for a parameter annotated ``hint``, or None."""
    if not conforms(value, hint):
        return f"expected {describe(hint)}"
    if any(not math.isfinite(number) for number in numbers_in(value)):
        return "expected a finite number"
    return None


def numbers_in(value: Any) -> Iterator[float]:
    if isinstance(value, float):
        yield value
    elif isinstance(value, list | dict):
        for item in value.values() if isinstance(value, dict) else value:
            yield from numbers_in(item)


def conforms(value: Any, hint: Any) -> bool:
    """Whether a JSON value is of the annotated type (an annotation this cannot read lets it through)."""
    origin, arguments = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if hint is None or hint is type(None):
        return value is None
    if origin in (typing.Union, types.UnionType):
        return any(conforms(value, argument) for argument in arguments)
    if origin is typing.Literal:
        return value in arguments
    if hint in (int, float):
        return isinstance(value, int | float if hint is float else int) and not isinstance(value, bool)
    if origin in (list, tuple, collections.abc.Sequence) or hint in (list, tuple):
        items = [a for a in arguments if a is not Ellipsis]
        return isinstance(value, list) and all(conforms(v, items[0] if len(items) == 1 else Any) for v in value)
    if origin is dict or hint is dict:
        return isinstance(value, dict) and all(conforms(v, arguments[1] if arguments else Any) for v in value.values())
    if origin is collections.abc.Callable:
        return False  # a function cannot be typed on the command line
    return isinstance(value, hint) if isinstance(hint, type) else True


PLURALS = {int: "integers", float: "numbers", bool: "true/false values", str: "strings"}


def describe(hint: Any) -> str:
    """A readable name of an annotation, as JSON calls its values: ``a number or null``."""
    origin, arguments = typing.get_origin(hint), typing.get_args(hint)
    names = {int: "an integer", float: "a number", bool: "true or false", str: "a string", type(None): "null"}
    if hint in names:
        return names[hint]
    if origin in (typing.Union, types.UnionType):
        return " or ".join(filter(None, (describe(argument) for argument in arguments)))
    if origin is typing.Literal:
        return "one of " + ", ".join(json.dumps(argument) for argument in arguments)
    if origin in (list, tuple, collections.abc.Sequence):
        return f"a list of {PLURALS.get(arguments[0], 'values')}" if arguments else "a list"
    if origin is dict or hint is dict:
        return "a JSON object"
    if origin is collections.abc.Callable:
        return ""  # accepted from Python (a schedule), never from the command line
    return getattr(hint, "__name__", str(hint))


def check_overrides(algo: str, overrides: dict[str, Any]) -> None:
    """``--set``: keys that are hyperparameters of ``algo``, values of their types (ranges: the constructor)."""
    from sb3_pwcq.builder import NOT_HYPERPARAMETERS, hyperparameters_of

    valid = hyperparameters_of(algo)
    for key, value in overrides.items():
        if key in NOT_HYPERPARAMETERS:
            instead = NOT_HYPERPARAMETERS[key]
            raise UsageError(f"--set {key}: not a hyperparameter" + (f"; use {instead}." if instead else "."))
        if key not in valid:
            name, hint = learner_class(algo).__name__, unknown_key_message(key, [*valid])
            raise UsageError(f"--set {key}: {name} has no hyperparameter {key!r}; {hint}.")
        problem = value_problem(value, valid[key])
        if problem:
            raise UsageError(f"--set {key}={shown(value)}: {problem}.")


def envs_with_demonstrator() -> list[str]:
    """The registered ids whose preset names a demonstration controller."""
    import gymnasium as gym

    from sb3_pwcq.presets import load_preset

    return [env_id for env_id in sorted(gym.registry) if load_preset(env_id).demonstration_controller]


def check_demonstrator(env_id: str, demo_episodes: int) -> None:
    from sb3_pwcq.builder import controllers_env_id
    from sb3_pwcq.presets import load_preset

    if demo_episodes and load_preset(controllers_env_id(env_id)).demonstration_controller is None:
        raise UsageError(
            f"--demo-episodes {demo_episodes}: {env_id} has no demonstrator in its preset; give --preset FILE.toml "
            f"naming yours (copy {SHIPPED_PRESET}; [demonstrations] controller = \"module:Class\"), --demos FILE.npz, "
            f"or --demo-episodes 0 (no supervised phase), or use an env that has one: "
            f"{', '.join(envs_with_demonstrator())}."
        )


def check_exploit_every(exploit_every: int, episodes: int) -> None:
    if exploit_every > episodes:
        raise UsageError(
            f"--exploit-every {exploit_every} is more than --episodes {episodes}: no exploitation trial would run; "
            f"use --exploit-every {episodes} or less."
        )


def load_checked_demonstrations(path: Path) -> Demonstrations:
    """``--demos``: a recording that :meth:`~sb3_pwcq.demonstrations.Demonstrations.load` reads."""
    from sb3_pwcq.demonstrations import DemonstrationFormatError, Demonstrations

    try:
        if not path.is_file():
            raise UsageError(f"--demos {path} does not exist; give a recording (.npz) that train wrote.")
        return Demonstrations.load(path)
    except (DemonstrationFormatError, OSError, ValueError) as error:
        raise UsageError(f"--demos {path}: {error}") from None


# ----------------------------------------------------------------------------- train
@dataclass
class TrainPlan:
    """What ``train`` checked: the run, the recording to reuse (None: record one), and whether it resumes."""

    config: TwoPhaseConfig
    demonstrations: Demonstrations | None
    out: Path
    resume: bool = False

    @property
    def checkpoints(self) -> Path:
        return self.out / CHECKPOINT_FOLDER


def check_train(args: argparse.Namespace) -> TrainPlan:
    """Everything ``train`` was told, cheapest first; ``--out`` last, so a refused command creates nothing.

    :raises UsageError: on the first mistake
    """
    from sb3_pwcq.experiment import TwoPhaseConfig

    if args.resume is not None:
        return check_resume(args)
    if args.out is None:
        raise UsageError("the following arguments are required: --out (or --resume OUT to continue a run)")
    if (args.out / CHECKPOINT_FOLDER / "run.json").exists():
        raise UsageError(
            f"--out {args.out} holds a stopped run; continue it with --resume {args.out}, or choose another --out."
        )
    env_id = check_env_id(args.env, "--env")
    preset = read_checked_preset(args.preset, env_id)
    check_exploit_every(args.exploit_every, args.episodes)
    overrides = dict(args.overrides)
    check_overrides(args.algo, overrides)
    check_env_kwargs(env_id, args.env_kwargs)
    demo_episodes = check_recording_options(args)
    demonstrations = load_checked_demonstrations(args.demos) if args.demos else None
    if demonstrations is None:
        check_demonstrator(env_id, demo_episodes)
    config = TwoPhaseConfig(
        algo=args.algo,
        env_id=env_id,
        seed=args.seed,
        demo_episodes=demo_episodes,
        episodes=args.episodes,
        exploit_every=args.exploit_every,
        hyperparameters=overrides,
        env_kwargs=args.env_kwargs,
        tensorboard_log=str(args.out / "tensorboard"),
        preset=preset,
        preset_file=str(args.preset) if args.preset is not None else None,
    )
    start_and_best = check_run(config, demonstrations)
    if args.demos is not None:
        check_learnable_recording(config, start_and_best, args.demos)
    check_out_dir(args.out)
    return TrainPlan(config, demonstrations, args.out)


def read_checked_preset(path: Path | None, env_id: str) -> dict[str, Any] | None:
    """``--preset FILE``: its tables, made ``env_id``'s preset in this process (None without the option)."""
    from sb3_pwcq.presets import use_preset_file

    try:
        data = use_preset_file(path, env_id) if path is not None else None
    except ValueError as error:
        raise UsageError(f"--preset {error}") from None
    if data is not None and data.get("tuned_from"):
        check_tuned_from(str(data["tuned_from"]), env_id)
    return data


def check_tuned_from(tuned_from: str, env_id: str) -> None:
    """A preset's ``tuned_from``: a registered id whose spaces are ``env_id``'s (its tuned values fit them)."""
    import gymnasium as gym

    check_env_id(tuned_from, "--preset's tuned_from")
    with native_output_silenced():
        theirs, ours = gym.make(tuned_from), gym.make(env_id)
    try:
        for kind in ("observation_space", "action_space"):
            if getattr(theirs, kind) != getattr(ours, kind):
                raise UsageError(
                    f"--preset: tuned_from = {tuned_from!r} has the {kind} {getattr(theirs, kind)}, {env_id} "
                    f"{getattr(ours, kind)}; its tuned values do not fit (drop tuned_from, or --set the values)."
                )
    finally:
        theirs.close()
        ours.close()


def check_learnable_recording(config: TwoPhaseConfig, start_and_best: tuple[float, float] | None, path: Path) -> None:
    """A table on an id without a preset starts at the algorithm's default; above every return ``--demos``
    reached, the greedy policy would ignore the recording (a new robot then stands still): refuse that.

    :param start_and_best: the table's start value and the recording's best discounted return (:func:`check_run`)
    """
    from sb3_pwcq.builder import controllers_env_id
    from sb3_pwcq.presets import load_preset

    if start_and_best is None or load_preset(controllers_env_id(config.env_id)).source is not None:
        return
    start, best = start_and_best
    if start > best:
        raise UsageError(
            f"--demos {path}: {config.env_id} has no preset, and the table would start at {start:g}, above every "
            f"return the recording reached (best {best:.1f}): the greedy policy would ignore it; give --preset "
            f"FILE.toml with the hyperparameters (copy {SHIPPED_PRESET}), or --set q_init=VALUE below {best:.1f}."
        )



def check_recording_options(args: argparse.Namespace) -> int:
    """``--demo-episodes`` as the run takes it (default 60 for a learner that uses a recording, else 0); a
    learner that learns without one refuses it and ``--demos``.

    :raises UsageError: for a recording given to such a learner
    """
    from sb3_pwcq.learners import DEFAULT_DEMO_EPISODES

    if LEARNERS[args.algo].demonstrations:
        return DEFAULT_DEMO_EPISODES if args.demo_episodes is None else args.demo_episodes
    given = "--demos" if args.demos else (f"--demo-episodes {args.demo_episodes}" if args.demo_episodes else None)
    if given:
        demos = f"{args.algo}_demos" if f"{args.algo}_demos" in DEEP else None
        instead = f"use --algo {demos} (the recording in a second replay buffer), or" if demos else "use"
        raise UsageError(f"{given}: {args.algo} learns without a recording; {instead} --demo-episodes 0.")
    return 0


def check_resume(args: argparse.Namespace) -> TrainPlan:
    """``train --resume OUT``: no other option (the run's are in its checkpoint folder), a run that stopped
    after learning began, and an OUT that can be written.

    :raises UsageError: on the first mistake
    """
    from sb3_pwcq.checkpoints import CheckpointError, read_run
    from sb3_pwcq.experiment import TwoPhaseConfig

    defaults = {name: args.parser.get_default(name) for name in RUN_OPTIONS}
    given = [f"--{name.replace('_', '-')}" for name in RUN_OPTIONS if getattr(args, name) != defaults[name]]
    if given:
        raise UsageError(
            f"--resume continues the run with its own options; drop {' '.join(given)} "
            f"(they are in {args.resume / CHECKPOINT_FOLDER / 'run.json'})."
        )
    folder = args.resume / CHECKPOINT_FOLDER
    if not folder.is_dir():
        done = (args.resume / "model.zip").is_file()
        what = "holds a finished run: nothing to resume" if done else "holds no stopped run of train"
        raise UsageError(f"--resume {args.resume} {what}.")
    try:
        run, demonstrations = read_run(folder)
    except CheckpointError as error:
        raise UsageError(f"--resume {args.resume}: {error}") from None
    check_out_dir(args.resume, "--resume")
    # the logs go where the folder is now, seen from here (the run may have been started elsewhere)
    config = TwoPhaseConfig(**{**run, "tensorboard_log": str(args.resume / "tensorboard")})
    return TrainPlan(config, demonstrations, args.resume, resume=True)


def run_train(args: argparse.Namespace, plan: TrainPlan) -> None:
    from sb3_pwcq.checkpoints import remove_checkpoints
    from sb3_pwcq.experiment import run_or_resume
    from sb3_pwcq.stopping import EStopPressed, OperatorStop

    stop = OperatorStop()
    with (
        Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=console,
            disable=args.no_progress,
        ) as progress,
        stop.catching_signals(),
    ):
        task = progress.add_task(f"{plan.config.algo} learning episodes", total=plan.config.episodes)

        def on_episode(episodes: int) -> None:
            progress.update(task, completed=episodes)

        try:
            result = run_or_resume(
                plan.config,
                plan.checkpoints,
                plan.demonstrations,
                on_episode=on_episode,
                stop=stop,
                tensorboard_log=plan.config.tensorboard_log if plan.resume else None,
            )
        except KeyboardInterrupt as interrupt:  # outside learning: recording, a reset, measuring the references
            recorded = getattr(interrupt, "demonstrations", None)  # a RecordingInterrupted keeps its episodes
            exit_stopped(args.parser, plan, str(interrupt) or "SIGINT", learning=False, recorded=recorded)
        except EStopPressed as error:
            args.parser.exit(1, f"{args.parser.prog}: error: --resume {plan.out}: {error}\n")
    if result.stopped is not None:
        result.model.get_env().close()
        exit_stopped(args.parser, plan, result.stopped, learning=True)
    console.print(summary_table(result))
    paths = write_outputs_or_rescue(result, plan.out, args.parser)
    result.model.get_env().close()
    remove_checkpoints(plan.checkpoints)  # the outputs supersede it
    console.print(f"wrote {', '.join(str(p) for p in paths.values())} and {plan.out / 'tensorboard'}")


def exit_stopped(
    parser: argparse.ArgumentParser,
    plan: TrainPlan,
    reason: str,
    learning: bool,
    recorded: Demonstrations | None = None,
) -> NoReturn:
    """The one line an operator's stop ends ``train`` with (exit status 128 + the signal's number, as a shell
    reports a process a signal ended; 130 for an e-stop): what was kept, and the command that continues.

    :param reason: ``"SIGINT"``, ``"SIGTERM"`` or ``"e-stop"``
    :param learning: whether the stop came while learning (the robot was then commanded to stand still)
    :param recorded: what a stop while recording kept (:class:`~sb3_pwcq.demonstrations.RecordingInterrupted`)
    """
    from sb3_pwcq.checkpoints import RUN_FILE, latest_name

    latest = latest_name(plan.checkpoints)
    resume = f"continue with: sb3-pwcq train --resume {plan.out}"
    if latest is not None:
        episodes = int(latest.split("-")[1])
        kept = f"after {episodes} learning episodes, saved in {plan.checkpoints}; {resume}"
    elif (plan.checkpoints / RUN_FILE).exists():
        kept = f"before the first learning episode; the recording is saved in {plan.checkpoints}; {resume}"
    elif recorded is not None and recorded.n_episodes:
        path = recorded.save(plan.out / "demonstrations-interrupted.npz")
        kept = (
            f"while recording: its {recorded.n_episodes} complete episodes are saved in {path} (the robot was sent "
            "its zero command); reuse them with --demos, or run the same command again"
        )
    else:
        kept = "before learning began: nothing was recorded or learned yet; run the same command again"
    if learning:
        kept = f"{kept} (the robot was commanded to stand still)"
    number = signal.Signals[reason] if reason in signal.Signals.__members__ else signal.SIGINT
    parser.exit(128 + number, f"{parser.prog}: stopped by {reason} {kept}\n")


def write_outputs_or_rescue(result: TwoPhaseResult, out: Path, parser: argparse.ArgumentParser) -> dict[str, Path]:
    """:func:`~sb3_pwcq.experiment.write_outputs`; if that fails, the model, the trials and the recording go
    to a fresh temporary folder first: an I/O error is then one line naming it (exit 1), a bug re-raised."""
    from sb3_pwcq.experiment import write_outputs

    try:
        return write_outputs(result, out)
    except Exception as error:
        rescue = rescue_outputs(result)
        where = f"the model, the trials and the recording were saved to {rescue} instead"
        if isinstance(error, OSError):
            parser.exit(1, f"{parser.prog}: error: writing the results to {out} failed ({one_line(error)}); {where}.\n")
        print(f"{parser.prog}: writing the results to {out} failed; {where}.", file=sys.stderr)
        raise


def rescue_outputs(result: TwoPhaseResult) -> Path:
    """Save what a run cannot do again cheaply (``model.zip``, ``exploit.csv``, ``demonstrations.npz``)."""
    from sb3_pwcq.experiment import write_trials_csv
    from sb3_pwcq.saving import save_learner

    folder = Path(tempfile.mkdtemp(prefix="sb3-pwcq-rescue-"))
    save_learner(result.model, folder / "model.zip")
    write_trials_csv(result.trials, folder / "exploit.csv")
    if result.demonstrations is not None:
        result.demonstrations.save(folder / "demonstrations.npz")
    return folder


def split_trials(trials: Sequence[Any]) -> list[tuple[str, Sequence[Any]]]:
    """First, middle and last ten trials (thirds when there are fewer than 30); no trial in two rows."""
    n = len(trials)
    if n >= 30:
        first, last, middle_start = 10, 10, (n - 10) // 2
        middle = trials[middle_start : middle_start + 10]
    else:
        first = math.ceil(n / 3)
        last = math.ceil((n - first) / 2)
        middle = trials[first : n - last]
    parts = [("first", trials[:first]), ("middle", middle), ("last", trials[n - last :] if last else [])]
    return [(f"{word} {len(part)}", part) for word, part in parts if part]


def success_cell(successes: Sequence[bool | None]) -> str:
    """The success rate of the episodes whose env said, or "unknown" if none did."""
    known = [s for s in successes if s is not None]
    if not known:
        return "unknown"
    rate = f"{sum(known) / len(known):.0%}"
    return rate if len(known) == len(successes) else f"{rate} of {len(known)}"


def main_job_table(data: Path) -> str:
    """The docs' table of the main job (``benchmarks/tables.py``): the first, middle and last ten trials of
    ``train``'s ``exploit.csv`` beside its ``references.json``, copied to ``data/main-job/``."""
    from sb3_pwcq.experiment import read_trials_csv

    trials = read_trials_csv(data / "main-job" / "exploit.csv")
    references = json.loads((data / "main-job" / "references.json").read_text())
    lines = ["| exploitation trials | mean steps | success |", "|---|---:|---:|"]
    for label, chosen in split_trials(trials):
        mean_steps = statistics.mean(t.steps for t in chosen)
        lines.append(f"| {label} | {mean_steps:.1f} | {success_cell([t.success for t in chosen])} |")
    names, means = (
        " / ".join(n.replace("_", "-") for n in references),
        " / ".join(f"{v:.1f}" for v in references.values()),
    )
    lines += [f"| {names} controller | {means} | |", "", "Steps per trial: " + " ".join(str(t.steps) for t in trials)]
    return "\n".join(lines) + "\n"


def summary_table(result: TwoPhaseResult) -> Table:
    """First, middle and last ten exploitation trials (thirds under 30), with the reference controllers."""
    trials = result.trials
    table = Table(title=f"{type(result.model).__name__} on {result.config.env_id}, seed {result.config.seed}")
    for column in ("", "trials", "mean steps", "success"):
        table.add_column(column, justify="right")
    for label, chosen in split_trials(trials):
        mean_steps = statistics.mean(t.steps for t in chosen)
        table.add_row(label, str(len(chosen)), f"{mean_steps:.1f}", success_cell([t.success for t in chosen]))
    for name, mean in result.reference_steps.items():
        table.add_row(f"{name} controller", "", f"{mean:.1f}", "")
    table.caption = (
        f"{len(trials)} trials · {result.total_env_steps} env steps "
        f"(demonstrations + learning + trials) · {result.wall_seconds:.1f} s"
    )
    if any(t.success is None for t in trials):
        table.caption += f" · success unknown: {result.config.env_id} gives no info['is_success']"
    table.caption += f"\n{exposure_summary_line(result.exposure)}"
    table.caption += f"\n{value_sources_line(result)}"
    overruns = control_period_line(result.model)
    if overruns:
        table.caption += f"\n{overruns}"
    return table


def value_sources_line(result: TwoPhaseResult) -> str:
    """Where the run's hyperparameters came from: the preset (its file), ``--set``, the env's
    ``pwcq_defaults``, the tuned YAML, the constructor's defaults."""
    from sb3_pwcq.presets import PRESET_DIR, load_preset

    config = result.config
    given = ", ".join(config.hyperparameters)
    if config.deep:
        return f"values: {result.source or 'untuned, SB3 defaults'}"
    preset = load_preset(config.env_id)
    from_preset = [key for key in preset.hyperparameters_for(config.algo) if key not in config.hyperparameters]
    parts = []
    if from_preset:
        source = preset.source  # a preset with values has a file
        name = f"sb3_pwcq/presets/{source.name}" if source.parent.resolve() == PRESET_DIR.resolve() else str(source)
        parts.append(f"the preset {name}: {', '.join(from_preset)}")
    if given:
        parts.append(f"--set: {given}")
    try:
        hook = result.model.get_env().get_attr("pwcq_defaults", indices=[0])[0] or {}
    except AttributeError:
        hook = {}
    hooked = [key for key in hook if key != "bins" or "bins" not in preset.hyperparameters.get("policy_kwargs", {})]
    if hooked:
        parts.append(f"the env's pwcq_defaults: {', '.join(hooked)}")
    parts.append(f"the rest: {type(result.model).__name__}'s defaults")
    return "values from " + "; ".join(parts)


def control_period_line(model: Any) -> str | None:
    """The control period's overruns in this process, where the env keeps one
    (:class:`~sb3_pwcq.wrappers.ControlPeriod`)."""
    from sb3_pwcq.wrappers import ControlPeriod

    venv = model.get_env()
    if venv is None or not any(venv.env_is_wrapped(ControlPeriod)):
        return None
    overruns, period = venv.get_attr("overruns", indices=[0])[0], venv.get_attr("period_s", indices=[0])[0]
    durations = venv.get_attr("durations", indices=[0])[0]
    return (
        f"control period {period * 1000:.0f} ms: {overruns} overruns in {durations.count} steps, "
        f"mean period {durations.mean * 1000:.1f} ms (this process)"
    )


# ----------------------------------------------------------------------------- evaluate
@dataclass
class EvaluatePlan:
    """What ``evaluate`` checked: the model, and the env it runs on (made, with the model's spaces)."""

    model: TabularAlgorithm
    env_id: str
    venv: VecEnv


def check_evaluate(args: argparse.Namespace) -> EvaluatePlan:
    """:raises UsageError: on a missing or unreadable model, an unknown env, or an env of other spaces"""
    model = load_checked_model(check_model_path(args.model))
    env_id = model_env_id(model, args.env, args.model)
    check_env_kwargs(env_id, args.env_kwargs)
    return EvaluatePlan(model, env_id, make_checked_vec_env(env_id, args.env_kwargs, args.seed, model))


def model_env_id(model: TabularAlgorithm, env_id: str | None, path: Path) -> str:
    """``--env`` if given, else the env the model was trained on (both checked)."""
    if env_id is not None:
        return check_env_id(env_id, "--env")
    wrappers = getattr(model, "sb3_pwcq_wrappers", None)
    known = wrappers["env_id"] if wrappers is not None else getattr(model, "env_id", None)
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError):  # train's run.json names it with its module
        known = json.loads((path.parent / "run.json").read_text())["config"]["env_id"]
    if known is None:
        raise UsageError(f"model {path} does not know its env; pass --env ID.")
    return check_env_id(known, "the model's env")


def run_evaluate(args: argparse.Namespace, plan: EvaluatePlan) -> None:
    from sb3_pwcq.protocol import greedy_episode

    observation, lengths, returns, successes = plan.venv.reset(), [], [], []
    for _ in range(args.episodes):
        steps, episode_return, success, observation = greedy_episode(plan.model, plan.venv, observation)
        lengths.append(steps)
        returns.append(episode_return)
        successes.append(success)
    plan.venv.close()
    name = getattr(plan.model, "algorithm_name", type(plan.model).__name__)
    table = Table(title=f"{name} on {plan.env_id}: {args.episodes} greedy episodes")
    for column in ("mean steps", "std", "mean return", "success"):
        table.add_column(column, justify="right")
    table.add_row(
        f"{statistics.mean(lengths):.1f}",
        f"{statistics.pstdev(lengths):.1f}",
        f"{statistics.mean(returns):.1f}",
        success_cell(successes),
    )
    if None in successes:
        table.caption = f"success unknown: {plan.env_id} gives no info['is_success']"
    console.print(table)


# ----------------------------------------------------------------------------- show
@dataclass
class ShowPlan:
    """What ``show`` checked: the model's file, a writable output folder, the rollout's env (``--video``)."""

    model_path: Path
    out: Path
    env_id: str | None


def check_show(args: argparse.Namespace) -> ShowPlan:
    """:raises UsageError: on a missing model, an unwritable output folder, or an env that cannot be filmed"""
    path = check_model_path(args.model)
    model = load_checked_model(path)
    if getattr(model, "sb3_pwcq_learner", None) is not None:
        raise UsageError(
            f"show draws a table's policy map and Q-values; model {path} is a {type(model).__name__} network: "
            "use sb3-pwcq evaluate or compare for it."
        )
    env_id = model_env_id(model, args.env, args.model) if args.video or args.env else None
    if args.video:
        check_renders_frames(env_id, model)
    out = args.out if args.out is not None else path.resolve().parent
    check_out_dir(out, "--out" if args.out is not None else "the model's folder (the default --out)")
    return ShowPlan(path, out, env_id)


def check_renders_frames(env_id: str, model: TabularAlgorithm) -> None:
    """``--video``: the env renders ``rgb_array`` frames and has the model's spaces."""
    modes = getattr(env_creator(env_id), "metadata", {}).get("render_modes", [])
    if "rgb_array" not in modes:
        raise UsageError(f"--video needs an env that renders rgb_array frames; {env_id} renders {modes or 'none'}.")
    make_checked_vec_env(env_id, {}, 0, model).close()


def run_show(args: argparse.Namespace, plan: ShowPlan) -> None:
    from sb3_pwcq.pictures import show as write_pictures

    paths = write_pictures(str(plan.model_path), out_dir=str(plan.out), video=args.video, env_id=plan.env_id)
    console.print("wrote " + ", ".join(str(p) for p in paths))


# ----------------------------------------------------------------------------- export
@dataclass
class ExportPlan:
    """What ``export`` checked: the model, and the policy file to write (its folder writable)."""

    model: TabularAlgorithm
    out: Path


def check_export(args: argparse.Namespace) -> ExportPlan:
    """:raises UsageError: on a missing or unreadable model, or a policy file that cannot be written"""
    path = check_model_path(args.model)
    model = load_checked_model(path)
    option = "--out" if args.out is not None else "the model's folder (the default --out)"
    out = export_path(args.out, path)
    check_out_dir(out.parent, option)
    return ExportPlan(model, out)


def export_path(out: Path | None, model_path: Path) -> Path:
    """The policy file ``--out`` names: ``policy.npz`` in a folder (the model's by default); ``.npz`` appended to
    a file name without it (``np.savez`` would append it anyway; the message then names the file written)."""
    if out is None:
        return model_path.resolve().parent / "policy.npz"
    with contextlib.suppress(OSError):  # a folder that cannot be looked at: check_out_dir says why
        if out.is_dir():
            return out / "policy.npz"
    return out if out.suffix == ".npz" else out.with_name(out.name + ".npz")


def run_export(args: argparse.Namespace, plan: ExportPlan) -> None:
    from sb3_pwcq.network_policy import export_network

    deep = getattr(plan.model, "sb3_pwcq_learner", None) is not None
    try:
        path = export_network(plan.model, plan.out) if deep else plan.model.export_policy(plan.out)
    except OSError as error:
        args.parser.exit(1, f"{args.parser.prog}: error: writing {plan.out} failed ({one_line(error)}).\n")
    except ValueError as error:
        args.parser.exit(2, f"{args.parser.prog}: error: {one_line(error)}\n")
    if deep:
        kinds = [w["kind"] for w in plan.model.sb3_pwcq_wrappers["observation"]] or ["none"]
        what = f"{type(plan.model).__name__}'s deterministic policy, observation wrappers inside: {', '.join(kinds)}"
    else:
        n_states, n_actions = plan.model.q_table.shape
        what = f"{plan.model.algorithm_name}, {n_states} cells × {n_actions} actions"
    console.print(f"wrote {path} ({what}; sb3_pwcq.deploy.load runs it with numpy alone)")


# ----------------------------------------------------------------------------- compare
@dataclass
class ComparePlan:
    """What ``compare`` checked: the runs, read, and the figure's file (its folder writable)."""

    runs: list[Any]
    figure: Path


def check_compare(args: argparse.Namespace) -> ComparePlan:
    """:raises UsageError: on a folder that holds no finished run of ``train``, or a figure that cannot be written"""
    from sb3_pwcq.compare import NotARun, read_trained_run

    runs = []
    for folder in args.runs:
        try:
            with native_output_silenced():
                runs.append(read_trained_run(folder))
        except NotARun as error:
            raise UsageError(str(error)) from None
    figure = args.figure if args.figure is not None else args.runs[0] / "compare.png"
    check_out_dir(figure.parent, "--figure")
    return ComparePlan(runs, figure)


def run_compare(args: argparse.Namespace, plan: ComparePlan) -> None:
    from sb3_pwcq.compare import COLUMNS, comparison, comparison_figure, describe

    rows, notes = comparison(plan.runs, args.late_episode)
    table = Table(title=f"{len(plan.runs)} runs of sb3-pwcq train")  # a learner per column: fits a narrow terminal
    table.add_column("", justify="left", no_wrap=True)
    for row in rows:
        table.add_column(row[0], justify="right")
    for index, label in enumerate(COLUMNS[1:], start=1):
        table.add_row(label, *(row[index] for row in rows))
    table.caption = "\n".join([*notes, *describe(plan.runs)])
    console.print(table)
    console.print(f"wrote {comparison_figure(plan.runs, plan.figure)}")


# ----------------------------------------------------------------------------- reproduce
def reproduce_parser() -> argparse.ArgumentParser:
    """``sb3_pwcq.reproduce``'s own parser, with one-line errors."""
    from sb3_pwcq import reproduce as module

    theirs = module.build_parser()
    return OneLineParser(prog=theirs.prog, description=theirs.description, parents=[theirs], add_help=False)


def check_reproduce(args: argparse.Namespace) -> None:
    """The grid's env ids, seeds, counts, backend, every run's construction, and ``--out`` (last).

    :raises UsageError: on the first mistake
    """
    envs = check_grid_values(args)
    for env_id in envs if args.preset is not None else ():
        read_checked_preset(args.preset, env_id)
    if not isinstance(args.env_kwargs, dict):
        example = '{"speed_separation": true}'
        raise UsageError(f"--env-kwargs {json.dumps(args.env_kwargs)}: give a JSON object, e.g. '{example}'.")
    for env_id in envs:
        check_env_kwargs(env_id, args.env_kwargs)
    check_backend(args)
    check_grid_runs(args, envs)
    check_out_dir(args.out)


def check_grid_values(args: argparse.Namespace) -> list[str]:
    """Env ids and seeds (each once, seeds in range) and counts in range; returns the env ids."""
    for option, values in (("--envs", args.envs), ("--seeds", args.seeds)):
        repeated = sorted({str(v) for v in values if values.count(v) > 1})
        if repeated:
            raise UsageError(f"{option} lists {', '.join(repeated)} more than once; give each once.")
    envs = [check_env_id(env_id, "--envs") for env_id in args.envs]
    for seed in args.seeds:
        if not 0 <= seed <= MAX_SEED:
            raise UsageError(f"--seeds {seed} is out of range: use integers in [0, {MAX_SEED}].")
    counts = (
        ("demo_episodes", 0),
        ("episodes", 1),
        ("exploit_every", 1),
        ("reference_episodes", 1),
        ("bootstrap_reps", 1),
    )
    for option, minimum in counts:
        value = getattr(args, option, minimum)
        if value < minimum:
            flag = "--" + option.replace("_", "-")
            raise UsageError(f"{flag} {value} is out of range: use an integer ≥ {minimum}.")
    check_exploit_every(args.exploit_every, args.episodes)
    return envs


def check_grid_runs(args: argparse.Namespace, envs: list[str]) -> None:
    """Every env's demonstrator, and every run's model built once (the ablations' on the first env)."""
    from sb3_pwcq.experiment import TwoPhaseConfig
    from sb3_pwcq.reproduce import ABLATIONS

    common = {"demo_episodes": args.demo_episodes, "episodes": args.episodes, "exploit_every": args.exploit_every}
    common["env_kwargs"] = getattr(args, "env_kwargs", {}) or {}
    for env_id in envs:
        check_demonstrator(env_id, args.demo_episodes)
        for algo in args.algos:
            check_run(TwoPhaseConfig(algo=algo, env_id=env_id, seed=args.seeds[0], **common))
    for algo, extra in ABLATIONS.values() if getattr(args, "ablations", False) else ():
        check_run(TwoPhaseConfig(algo=algo, env_id=envs[0], seed=args.seeds[0], **{**common, **extra}))


def check_backend(args: argparse.Namespace) -> None:
    """``--workers`` at least 1, Ray installed for ``--backend ray``, ``--address`` only with it."""
    workers, address = getattr(args, "workers", None), getattr(args, "address", None)
    if workers is not None and workers < 1:
        raise UsageError(f"--workers {workers} is out of range: use an integer ≥ 1 (default: all cores).")
    if args.backend == "ray" and (missing := missing_extra_message("ray")):
        raise UsageError(f"--backend ray {missing} (or use --backend local).")
    if address is not None and args.backend != "ray":
        raise UsageError(f"--address {address} is for --backend ray (the backend is {args.backend}).")


def reproduce(arguments: Sequence[str]) -> None:
    """Check ``sb3-pwcq reproduce``'s arguments as its own parser reads them, then run it."""
    from sb3_pwcq.reproduce import main as reproduce_main

    parser = reproduce_parser()
    args = parser.parse_args(arguments)
    try:
        check_reproduce(args)
    except UsageError as error:
        parser.error(str(error))
    reproduce_main(list(arguments))


# ----------------------------------------------------------------------------- main
def tune(arguments: Sequence[str]) -> None:
    """``sb3-pwcq tune``: :mod:`sb3_pwcq.tune` checks its own arguments (one line on stderr if wrong)."""
    require_extra("tune", "sb3-pwcq tune", command=True)
    from sb3_pwcq.tune import main as tune_main

    tune_main(list(arguments))


def main(argv: Sequence[str] | None = None) -> None:
    """``sb3-pwcq``: check what was typed (one line on stderr and exit status 2 if wrong), then work."""
    arguments = list(sys.argv[1:] if argv is None else argv)
    if "" not in sys.path and os.getcwd() not in sys.path:  # as `python -m` does: a module:Id in this folder imports
        sys.path.insert(0, os.getcwd())
    delegated = {"reproduce": reproduce, "tune": tune}  # their options belong to their modules' own parsers
    if arguments[:1] and arguments[0] in delegated:
        delegated[arguments[0]](arguments[1:])
        return
    args = build_parser().parse_args(arguments)
    if args.command in delegated:
        delegated[args.command](args.arguments)
        return
    checks = {"train": check_train, "evaluate": check_evaluate, "show": check_show, "export": check_export}
    checks["compare"] = check_compare
    runs = {"train": run_train, "evaluate": run_evaluate, "show": run_show, "export": run_export}
    runs["compare"] = run_compare
    try:
        plan = checks[args.command](args)
    except UsageError as error:
        args.parser.error(str(error))
    runs[args.command](args, plan)


if __name__ == "__main__":
    main()

"""Same seed → the same bits: the golden files under ``tests/data/bit_identity/`` were made before the
throughput work of issue 20, and every speed-up must leave them byte-identical.

Three kinds of result are pinned:

- the per-run CSVs of a tiny Figure 2 grid through the real ``reproduce`` code path (both envs, all five
  algorithms, one seed, the exploitation protocol, demonstrations);
- the ``exploit.csv`` and the Q-table of one ``sb3-pwcq train`` run;
- a digest of each algorithm's Q-table, visit counts and episode statistics after a plain ``learn()`` on
  FrozenLake (one env and two) and on the robot.

Regenerate the golden files only for a change that is *meant* to change results:
``python tests/test_bit_identity.py --write``.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_pwcq_envs  # noqa: F401  (registers the robot's ids)
from sb3_pwcq import PWCQ, PWCQLB, QLB, QHat, QLearning, cli, load_model, reproduce
from sb3_pwcq.tabular import TabularAlgorithm

GOLDEN = Path(__file__).parent / "data" / "bit_identity"
GRID = [
    "--algos", "q", "qhat", "qlb", "pwcq", "pwcqlb",
    "--envs", "OmniRobotGoToBall-v0", "OmniRobotGoToBallNonStationary-v0",
    "--seeds", "3",
    "--demo-episodes", "2",
    "--episodes", "4",
    "--exploit-every", "2",
    "--reference-episodes", "1",
    "--no-ablations",
    "--backend", "serial",
    "--no-progress",
    "--bootstrap-reps", "10",
]  # fmt: skip
TRAIN = [
    "train", "--algo", "pwcqlb", "--env", "OmniRobotGoToBall-v0",  # the env the golden files were made on
    "--demo-episodes", "2", "--episodes", "6", "--exploit-every", "2", "--seed", "5",
]  # fmt: skip
ALGORITHMS = (QLearning, QHat, QLB, PWCQ, PWCQLB)
FROZEN_LAKE_STEPS, ROBOT_STEPS = 10_000, 2_000


def grid_csvs(out: Path) -> dict[str, bytes]:
    """The per-run CSVs of the tiny grid, run into ``out``."""
    reproduce.main([*GRID, "--out", str(out)])
    return {path.name: path.read_bytes() for path in sorted((out / "runs").glob("*.csv"))}


def train_outputs(out: Path) -> dict[str, bytes]:
    """``exploit.csv`` of one ``train`` run and its saved Q-table's bytes."""
    cli.main([*TRAIN, "--out", str(out), "--no-progress"])
    table = load_model(out / "model.zip").q_table
    return {"train-exploit.csv": (out / "exploit.csv").read_bytes(), "train-q_table.sha256": _sha(table).encode()}


def _sha(*arrays: np.ndarray) -> str:
    digest = hashlib.sha256()
    for array in arrays:
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def learn_digest(model: TabularAlgorithm, steps: int) -> str:
    """``learn(steps)``, then a digest of the table, the visits, the counters and the episodes' (r, l)."""
    model.learn(total_timesteps=steps)
    episodes = [(ep["r"], ep["l"]) for ep in model.ep_info_buffer]
    counters = [model.num_timesteps, model._episode_num, model._n_updates, repr(model.exploration_rate)]
    return _sha(model.policy.q_values, model.policy.visits) + f" {json.dumps(counters)} {json.dumps(episodes)}"


def frozen_lake(n_envs: int) -> gym.Env | DummyVecEnv:
    if n_envs == 1:
        return gym.make("FrozenLake-v1", map_name="8x8")
    return DummyVecEnv([lambda: Monitor(gym.make("FrozenLake-v1", map_name="8x8"))] * n_envs)


def learn_digests() -> dict[str, str]:
    """One digest per algorithm and env (FrozenLake with one and two envs, the robot)."""
    digests = {}
    for algo in ALGORITHMS:
        kwargs = {"q_init": 1.0} if algo is QHat else {}
        for n_envs in (1, 2):
            model = algo(frozen_lake(n_envs), learning_rate=0.1, seed=7, **kwargs)
            digests[f"{algo.__name__}-FrozenLake-n{n_envs}"] = learn_digest(model, FROZEN_LAKE_STEPS)
        model = algo(gym.make("OmniRobotGoToBall-v0"), seed=7)
        digests[f"{algo.__name__}-OmniRobotGoToBall"] = learn_digest(model, ROBOT_STEPS)
    return digests


def everything(tmp: Path) -> dict[str, bytes]:
    files = grid_csvs(tmp / "grid")
    files.update(train_outputs(tmp / "train"))
    files["learn-digests.json"] = (json.dumps(learn_digests(), indent=1, sort_keys=True) + "\n").encode()
    return files


def test_results_are_bit_identical_to_the_golden_files(tmp_path: Path) -> None:
    golden = {path.name: path.read_bytes() for path in sorted(GOLDEN.iterdir())}
    assert len(golden) == 10 + 3, "the golden files are missing: python tests/test_bit_identity.py --write"
    now = everything(tmp_path)
    assert sorted(now) == sorted(golden)
    for name, content in golden.items():
        if name == "learn-digests.json":
            assert json.loads(now[name]) == json.loads(content)
        else:
            assert now[name] == content, name


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python tests/test_bit_identity.py --write  (rewrites the golden files)")
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        GOLDEN.mkdir(parents=True, exist_ok=True)
        for name, content in everything(Path(folder)).items():
            (GOLDEN / name).write_bytes(content)
            print("wrote", GOLDEN / name)

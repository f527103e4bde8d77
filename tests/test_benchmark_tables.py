"""The generated tables of ``benchmarks/controllers.py``, ``pretraining.py`` and ``diagnose_level.py``: each
renderer formats its data file alone (no env, no run), here on small hand-made data."""

from __future__ import annotations

import csv
import importlib
import json
import sys
from pathlib import Path
from types import ModuleType

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
CURVES = ([140, 142, 200, 150], [50, 40, 60, 70], [30, 45, 200, 200])  # sub-optimal, expert, rush: steps per trial


def script(name: str) -> ModuleType:
    """``benchmarks/`` is not a package: import the script from its folder (its neighbours too)."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    return importlib.import_module(name)


def test_controllers_tables_from_their_csv(tmp_path: Path) -> None:
    controllers = script("controllers")
    rows = [
        {
            "controller": name,
            "episode": i + 1,
            "seed": 10 + i,
            "steps": steps,
            "success": steps < 200,
            "knocked": name.startswith("Rush") and i == 0,
            "battery": 1.0 - 0.125 * i,
            "wheel_fault": i >= 2,
        }
        for name, curve in zip(controllers.CONTROLLERS, CURVES, strict=True)
        for i, steps in enumerate(curve)
    ]
    for env_id in controllers.TABLES:
        controllers.write_rows(tmp_path / controllers.data_file(env_id), rows)
    assert controllers.read_rows(tmp_path / controllers.data_file(controllers.STATIONARY)) == rows

    stationary = controllers.stationary_table(tmp_path)
    assert stationary.startswith("4 trials per controller, seeds 10..13, ball at 250 cm")
    # faster than the expert on the same seed: 30 < 50 only
    assert "| RushController (full speed) | 118.8 | 81.4 | 30 | 200 | 50% | 25% | 25% |" in stationary
    assert "Sub-optimal / expert mean steps: 2.87 " in stationary  # 158 / 55

    split = controllers.nonstationary_table(tmp_path)
    assert "the wheel fault from episode 3." in split
    assert "| controller | mean steps 1–2 | battery after 2 | mean steps 3–4 | success 3–4 | battery after 4 |" in split
    assert "| ExpertController | 45.0 | 0.875 | 65.0 | 100% | 0.625 |" in split


def test_pretraining_table_from_its_csv(tmp_path: Path) -> None:
    pretraining = script("pretraining")
    with (tmp_path / pretraining.DATA_FILE).open("w", newline="", encoding="utf-8") as file:
        writer = csv.DictWriter(file, fieldnames=pretraining.COLUMNS)
        writer.writeheader()
        for algo, steps in (("QLearning", [140, 200]), ("QHat", [200, 200])):
            for seed in (0, 1):
                for trial, n in enumerate(steps):
                    writer.writerow(
                        dict(algorithm=algo, recording_seed=seed, demonstrations=60, trial=trial,
                             env_seed=1000 * seed + trial, steps=n + seed, success=int(n < 200))
                    )  # fmt: skip
    table = pretraining.pretraining_table(tmp_path)
    assert table.startswith("2 recordings (seeds 0, 1) of 60 demonstrations, then 2 greedy trials each")
    assert "| QLearning | 50% | 140.5 | 4 |" in table
    assert "| QHat | 0% | — | 4 |" in table


def test_diagnose_level_table_one_column_per_setting(tmp_path: Path) -> None:
    diagnose_level = script("diagnose_level")

    def report(setting: str, seed: int, alpha: float) -> dict:
        return {
            "setting": setting,
            "seed": seed,
            "after pretraining": {
                "tried pairs at floor": 0.95,
                "best tried value (median of visited cells)": -100.0,
                "pretrained greedy steps": 150.0 + seed,
            },
            "timeouts": 3,
            "two-cell cycles": 2,
            "final timeouts by kind": {"stall": 1, "two-cell cycle": 2},
            "mid-run traced trials after a protocol timeout": {"reached": 5, "stall": 2, "two-cell cycle": 3},
            "protocol timeouts after trial 10": 1,
            "step sizes": {"greedy α (median)": alpha},
            "local moves per explorative draw": {"speed +1 only": 0.035, "rotation +1 toward ball only": 0.25},
        }

    saved = {
        "env": "OmniRobotGoToBall-v0",
        "seeds": [0, 1],
        "settings": {"earlier": {"visit_decay": 0.8}, "recommended": {}},
        "reports": [report("earlier", 0, 0.024), report("earlier", 1, 0.039)]
        + [report("recommended", seed, 0.05) for seed in (0, 1)],
    }
    (tmp_path / diagnose_level.DATA_FILE).write_text(json.dumps(saved), encoding="utf-8")
    lines = diagnose_level.measurement_table(tmp_path).splitlines()
    assert lines[2] == "| hypothesis | measurement | earlier | recommended |"
    rows = [line.split(" | ")[2:] for line in lines[4:]]
    assert len(rows) == len(diagnose_level.ROWS)
    assert rows[0] == ["95 %; −100.0", "95 %; −100.0 |"]
    assert rows[1] == ["150.5", "150.5 |"]
    assert rows[2] == ["6 / 40, 4 (2 stalls)", "6 / 40, 4 (2 stalls) |"]
    assert rows[3] == ["2; cycle 6, stall 4, other 0 of 20", "2; cycle 6, stall 4, other 0 of 20 |"]
    assert rows[4] == ["0.024–0.039", "0.05 |"]
    assert rows[5] == ["3.5 % / 25 %", "3.5 % / 25 % |"]
    assert rows[6] == ["4 of 20", "4 of 20 |"]

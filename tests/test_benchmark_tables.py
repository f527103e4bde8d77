"""The generated tables of ``benchmarks/calibration/controllers.py``, ``benchmarks/options/pretraining.py``,
``benchmarks/diagnosis/diagnose_level.py`` and ``benchmarks/headline/speed_separation_grid.py``: each renderer
formats its data file alone (no env, no run), here on small hand-made data."""

from __future__ import annotations

import csv
import importlib
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
CURVES = ([140, 142, 200, 150], [50, 40, 60, 70], [30, 45, 200, 200])  # sub-optimal, expert, rush: steps per trial


def script(name: str) -> ModuleType:
    """``benchmarks/`` is not a package: import the script from its folder (its neighbours too)."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    return importlib.import_module(name)


def test_controllers_tables_from_their_csv(tmp_path: Path) -> None:
    controllers = script("calibration.controllers")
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
    pretraining = script("options.pretraining")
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
    diagnose_level = script("diagnosis.diagnose_level")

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


# ----------------------------------------------------------------------------- kickoff_start.py: the three rules
def calibration_data() -> dict:
    """2 trials per cell (the population std of ``[a − d, a + d]`` is ``d``). Rule 1's k per bearing: 0° → 1
    (std 9), 15° → 1.5 (std 11.5), 30° → 0.5 (10.5 and 9.5 tie: the smaller k). Rule 2 at those k: the experts'
    means 45, 50 and 53, so 15°; the experts at the other k (48 exactly) are decoys."""
    grid = {  # (bearing, k): (sub-optimal steps, expert steps)
        (0, 0.5): ([146, 154], [48, 48]),
        (0, 1.0): ([141, 159], [40, 50]),
        (0, 1.5): ([137, 163], [48, 48]),
        (15, 0.5): ([144, 156], [48, 48]),
        (15, 1.0): ([138, 162], [48, 48]),
        (15, 1.5): ([140, 163], [46, 54]),
        (30, 0.5): ([140, 161], [50, 56]),
        (30, 1.0): ([141, 160], [48, 48]),
        (30, 1.5): ([130, 170], [48, 48]),
    }
    cells = [
        {"bearing": b, "scale": k, "controller": controller, "steps": steps}
        for (b, k), pair in grid.items()
        for controller, steps in zip(("sub_optimal", "expert"), pair, strict=True)
    ]
    return {"episodes": 2, "cells": cells}


def test_kickoff_rules_1_and_2_pick_the_scale_per_bearing_then_the_bearing() -> None:
    """Pins rule 1 (std nearest 10, the smaller k on a tie) and rule 2 (expert nearest 48 at each bearing's own k)."""
    kickoff_start = script("calibration.kickoff_start")
    data = calibration_data()
    cells = kickoff_start.calibration_cells(data)
    assert [kickoff_start.chosen_scale(cells, b) for b in (0, 15, 30)] == [1.0, 1.5, 0.5]
    assert kickoff_start.chosen_start(data) == (15, 1.5)


def test_kickoff_rule_2_tie_goes_to_the_smaller_bearing() -> None:
    """Pins rule 2's tie: experts at 46 (0°) and 50 (15°) are both 2 from 48, and 0° wins in either cell order."""
    kickoff_start = script("calibration.kickoff_start")
    data = calibration_data()
    for cell in data["cells"]:
        if (cell["bearing"], cell["scale"], cell["controller"]) == (0, 1.0, "expert"):
            cell["steps"] = [44, 48]
    assert kickoff_start.chosen_start(data) == (0, 1.0)
    data["cells"].reverse()
    assert kickoff_start.chosen_start(data) == (0, 1.0)


def fault_data() -> dict:
    """Grips out of order; 0.6 and 0.65 fail after the fault, 0.7 and 0.8 never do: rule 3 picks 0.7."""

    def grip(g: float, steps: list[int], successes: int) -> dict:
        return {"grip": g, "after_fault_steps": steps, "after_fault_successes": successes,
                "turn_deg": 12.34, "right_m": 0.456, "ahead_m": 1.234}  # fmt: skip

    return {
        "grips": [
            grip(0.8, [50, 60, 70, 80], 4),
            grip(0.6, [200, 150, 200], 1),
            grip(0.7, [60, 70, 80, 90], 4),
            grip(0.65, [100, 200, 120, 110], 3),
        ]
    }


def test_kickoff_rule_3_is_the_lowest_grip_with_every_trial_a_success() -> None:
    """Pins rule 3: 0.7 (not 0.6 or 0.65, which failed; not 0.8, higher), and a ValueError when no grip qualifies."""
    kickoff_start = script("calibration.kickoff_start")
    data = fault_data()
    assert kickoff_start.chosen_grip(data) == 0.7
    for g in data["grips"]:
        g["after_fault_successes"] = len(g["after_fault_steps"]) - 1
    with pytest.raises(ValueError, match="no grip on the grid"):
        kickoff_start.chosen_grip(data)


def test_kickoff_calibration_table_from_its_json(tmp_path: Path) -> None:
    """Pins the calibration table's rows: each bearing's k, mean ± population std at it, the stds per k, the mark."""
    kickoff_start = script("calibration.kickoff_start")
    (tmp_path / kickoff_start.CALIBRATION).write_text(json.dumps(calibration_data()), encoding="utf-8")
    lines = kickoff_start.calibration_table(tmp_path).splitlines()
    assert lines[0].startswith("2 consecutive trials per controller and cell (seed 20000); mean ± std steps.")
    assert lines[2].endswith("| sub-optimal's std at k = 0.5 / 1 / 1.5 |")
    assert lines[4:7] == [
        "| 0° | 1 | 150.0 ± 9.0 | 45.0 ± 5.0 | 4.0 / 9.0 / 13.0 |",
        "| 15° **(chosen)** | 1.5 | 151.5 ± 11.5 | 50.0 ± 4.0 | 6.0 / 12.0 / 11.5 |",
        "| 30° | 0.5 | 150.5 ± 10.5 | 53.0 ± 3.0 | 10.5 / 9.5 / 20.0 |",
    ]
    assert lines[-1] == "Chosen: ball at 15°, reset error 15 cm per axis and 15°."


def test_kickoff_fault_table_from_its_json(tmp_path: Path) -> None:
    """Pins the fault table's rows, in the data's order: drift, mean (population std) after the fault, failures."""
    kickoff_start = script("calibration.kickoff_start")
    (tmp_path / kickoff_start.FAULT).write_text(json.dumps(fault_data()), encoding="utf-8")
    rows = [line for line in kickoff_start.fault_table(tmp_path).splitlines() if line.startswith("| 0.")]
    assert rows == [
        "| 0.8 | 12.3° | 0.46 m | 1.23 m | 65.0 (11.2) | 0 / 4 |",
        "| 0.6 | 12.3° | 0.46 m | 1.23 m | 183.3 (23.6) | 2 / 3 |",  # std √(5000 / 9) = 23.57
        "| 0.7 **(chosen)** | 12.3° | 0.46 m | 1.23 m | 75.0 (11.2) | 0 / 4 |",  # std √125 = 11.18
        "| 0.65 | 12.3° | 0.46 m | 1.23 m | 132.5 (39.6) | 1 / 4 |",  # std √(6275 / 4) = 39.61
    ]


# ----------------------------------------------------------------------------- diagnose_qlearning.py
def test_diagnosis_table_one_row_per_setting_with_runs(tmp_path: Path) -> None:
    """Pins the diagnosis rows: SETTINGS' order, the mean last-10, the summed late timeouts, the mean shares."""
    diagnose_qlearning = script("diagnosis.diagnose_qlearning")
    preset, pwcqlb = "Q-learning, the preset", "PWC-Q_LB, the preset"

    def run(name: str, seed: int, last10: float, timeouts: int, tied: float, floor: float, shown: float) -> dict:
        return {"name": name, "seed": seed, "last10": last10, "late_timeouts": timeouts, "late_trials": 20,
                "tied": tied, "floor": floor, "demonstrated": shown}  # fmt: skip

    saved = {
        "seeds": [100, 101],
        "runs": [
            run(pwcqlb, 100, 60.0, 0, 0.1, 0.0, 0.2),
            run(pwcqlb, 101, 70.0, 0, 0.3, 0.0, 0.4),
            run(preset, 100, 150.0, 3, 0.5, 0.25, 0.9),
            run(preset, 101, 161.0, 1, 0.7, 0.35, 1.0),
        ],
    }
    (tmp_path / "diagnose-qlearning.json").write_text(json.dumps(saved), encoding="utf-8")
    lines = diagnose_qlearning.diagnosis_table(tmp_path).splitlines()
    assert lines[0].startswith("`OmniRobotKickoff-v0`, seeds 100–101 (tuning seeds)")
    assert lines[2] == (
        "| setting | last-10 mean | late trials at 200 | row tied at its max | max still at −100 "
        "| the demonstrated action |"
    )
    assert lines[4:] == [
        "| Q-learning, the preset | 155.5 | 4 / 40 | 60% | 30% | 95% |",
        "| PWC-Q_LB, the preset | 65.0 | 0 / 40 | 20% | 0% | 30% |",
    ]


# ----------------------------------------------------------------------------- first_contact.py
def test_first_contact_is_the_first_cycle_of_learning_episodes_shorter_than_their_limit() -> None:
    first_contact = script("diagnosis.first_contact")
    cycle = first_contact.CYCLE  # 5 learning episodes of 200 steps
    trials = [
        {"learning_episodes": 5, "learning_timesteps": cycle},
        {"learning_episodes": 10, "learning_timesteps": 2 * cycle},
        {"learning_episodes": 15, "learning_timesteps": 3 * cycle - 1},  # one episode ended at the ball
        {"learning_episodes": 20, "learning_timesteps": 4 * cycle - 1},
    ]
    assert first_contact.first_contact(trials) == 15
    assert first_contact.first_contact(trials[:2]) is None


# ----------------------------------------------------------------------------- speed_separation_grid.py
def fight_runs(path: Path, runs: list[tuple[str, str, int, float, int, int, int]]) -> Path:
    """A fair fight's ``runs.csv``: (algorithm, budget, seed, last-10, late timeouts, hard touches, boards)."""
    path.mkdir(parents=True)
    with (path / "runs.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["algorithm", "env_id", "budget", "seed", "last10_mean", "late_timeouts",
                         "learning_episodes", "trial_episodes", "learning_hard_touches", "trial_hard_touches",
                         "learning_wall_episodes", "trial_wall_episodes"])  # fmt: skip
        for algorithm, budget, seed, last10, late, hard, boards in runs:
            writer.writerow([algorithm, "OmniRobotKickoffContinuous-v0", budget, seed, last10, late, 40, 10, hard, 0,
                             boards, 0])  # fmt: skip
    return path


def test_with_and_without_the_layer_pairs_the_seeds_both_ran(tmp_path: Path) -> None:
    """Only 1x runs, only the seeds both sides ran; hard touches per 100 of the 50 on-line episodes."""
    grid = script("headline.speed_separation_grid")
    without = fight_runs(tmp_path / "without", [
        ("sac_demos", "1x", 0, 50.0, 1, 10, 2), ("sac_demos", "1x", 1, 60.0, 0, 5, 0),
        ("sac_demos", "1x", 2, 99.0, 9, 50, 9), ("sac_demos", "10x", 0, 10.0, 0, 0, 0),
    ])  # fmt: skip
    with_layer = fight_runs(
        tmp_path / "with", [("sac_demos", "1x", 0, 40.0, 0, 0, 0), ("sac_demos", "1x", 1, 45.0, 0, 1, 0)]
    )
    result = grid.compare(grid.fight_scores(without), grid.fight_scores(with_layer))
    row = result["sac_demos | OmniRobotKickoffContinuous-v0"]
    assert row["runs"] == 2 and row["seeds"] == [0, 1]
    assert row["hard_per_100_without"]["value"] == pytest.approx((20.0 + 10.0) / 2)
    assert row["hard_per_100_with"]["value"] == pytest.approx((0.0 + 2.0) / 2)
    assert (row["late_without"], row["late_with"], row["boards_without"], row["boards_with"]) == (1, 0, 2, 0)
    assert row["p_better_last10"]["value"] == 1.0  # 40 and 45 beat 50 and 60 in every pairing

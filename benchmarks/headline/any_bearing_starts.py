"""Where each trial of the recorded any-bearing grid started, from a rerun that must match it step for step.

The any-bearing grid (``docs/results/data/figure2/``) was recorded before ``sb3-pwcq reproduce`` kept each
trial's first observation. Every run is deterministic, so rerunning its five algorithms on
``OmniRobotGoToBall-v0`` gives the same trials plus their starts:

    sb3-pwcq reproduce --envs OmniRobotGoToBall-v0 --no-ablations --out results/figure2-any
    python benchmarks/headline/any_bearing_starts.py results/figure2-any   # check, then copy starts.csv and tabulate

This script refuses (exit 1, naming the first run that differs) unless every rerun trial equals the recorded
one; then it copies the rerun's ``starts.csv`` beside the recorded data and writes the table of the late
trials by where the ball started (``docs/results/any-bearing-by-start.md``).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import RESULTS, write_table  # benchmarks/tables.py

from sb3_pwcq.reproduce import FIGURE2_DATA, read_grid_data
from sb3_pwcq_envs import ANY_BEARING_IDS


def differing_runs(rerun: Path, recorded: Path) -> list[str]:
    """The rerun's runs whose trials are not the recorded ones (name, env, seed)."""
    recorded_trials = {(r["name"], r["env"], r["seed"]): r["trials"] for r in read_grid_data(recorded)[0]}
    return [
        f"{r['name']} on {r['env']}, seed {r['seed']}"
        for r in read_grid_data(rerun)[0]
        if recorded_trials.get((r["name"], r["env"], r["seed"])) != r["trials"]
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("rerun", type=Path, help="the rerun's --out folder")
    args = parser.parse_args()
    recorded = RESULTS / "data" / FIGURE2_DATA[ANY_BEARING_IDS]
    differ = differing_runs(args.rerun, recorded)
    if differ:
        print(f"the rerun differs from the recorded grid: {differ[0]} (and {len(differ) - 1} more)", file=sys.stderr)
        return 1
    runs = len(read_grid_data(args.rerun)[0])
    shutil.copy(args.rerun / "starts.csv", recorded / "starts.csv")
    path = write_table("any-bearing-by-start.md", "sb3_pwcq.reproduce:start_bearing_table")
    print(f"{runs} rerun runs equal the recorded ones, trial for trial; wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Stop and resume on the main job: is a run stopped by Ctrl-C and resumed the run that was never stopped?

1. The README's main job (``sb3-pwcq train``: PWC-Q_LB on ``OmniRobotKickoff-v0``, 60 demonstration episodes,
   150 learning episodes, a trial every 5, seed 0) runs uninterrupted into OUT, then is moved aside.
2. The same command runs into the same OUT (the model keeps its tensorboard folder's path, so both runs must
   use one) and gets SIGINT once its checkpoint holds ``--stop-after`` learning episodes; then
   ``sb3-pwcq train --resume OUT`` finishes it.
3. Compared: the bytes of ``model.zip`` and ``exploit.csv`` of both runs (sha256), the stop's exit status and
   its one-line message.
4. What the checkpoints cost: the same run through :func:`~sb3_pwcq.experiment.run_two_phase` with and
   without a checkpoint at every episode's end, alternating, the median of ``--repeats`` (the recording and
   the reference controllers measured once, outside the timing).

    python benchmarks/cost/stop_resume.py [--stop-after 70] [--repeats 3] [--results docs/results]

``--results docs/results`` writes ``docs/results/data/stop-resume.json`` and the table ``stop-resume.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: tables.py and the folders
from tables import publish  # benchmarks/tables.py: the docs' generated tables

import sb3_pwcq_envs  # noqa: F401  (registers the ids)
from sb3_pwcq.checkpoints import latest_name
from sb3_pwcq.experiment import TwoPhaseConfig, record_demonstrations, reference_steps, run_two_phase

MAIN_JOB = [
    *("train", "--algo", "pwcqlb", "--env", "OmniRobotKickoff-v0", "--demo-episodes", "60"),
    *("--episodes", "150", "--exploit-every", "5", "--seed", "0", "--no-progress"),
]  # the README's first command
COMPARED = ("model.zip", "exploit.csv")


def train(*arguments: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "sb3_pwcq", *arguments], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )


def digests(folder: Path) -> dict[str, str]:
    return {name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in COMPARED}


def stop_and_resume(out: Path, stop_after: int) -> dict[str, Any]:
    """The main job uninterrupted, then stopped by SIGINT and resumed, in the same folder."""
    start = time.perf_counter()
    whole = train(*MAIN_JOB, "--out", str(out))
    whole.communicate()
    whole_seconds = time.perf_counter() - start
    shutil.move(out, out.with_name("whole"))

    start = time.perf_counter()
    stopped = train(*MAIN_JOB, "--out", str(out))
    while (latest_name(out / "checkpoint") or "") < f"episode-{stop_after:05d}":
        if stopped.poll() is not None:
            raise RuntimeError(f"the run ended before it was stopped: {stopped.stderr.read()}")
        time.sleep(0.02)
    stopped.send_signal(signal.SIGINT)
    _, message = stopped.communicate()
    kept = latest_name(out / "checkpoint")
    resumed = train("train", "--resume", str(out), "--no-progress")
    _, resume_errors = resumed.communicate()
    if resumed.returncode != 0:
        raise RuntimeError(f"train --resume failed: {resume_errors}")
    return {
        "stopped_exit_status": stopped.returncode,
        "stop_message": message.strip().replace(str(out), "OUT"),  # the temporary folder says nothing
        "stop_message_lines": len(message.splitlines()),
        "checkpoint_at_stop": kept,
        "uninterrupted": digests(out.with_name("whole")),
        "stopped_and_resumed": digests(out),
        "uninterrupted_seconds": whole_seconds,
        "stopped_and_resumed_seconds": time.perf_counter() - start,
    }


def checkpoint_cost(repeats: int, folder: Path) -> dict[str, Any]:
    """Wall seconds of the main job's learning with and without checkpoints, alternating."""
    config = TwoPhaseConfig(env_id="OmniRobotKickoff-v0", seed=0, demo_episodes=60, episodes=150, exploit_every=5)
    demonstrations, references = record_demonstrations(config), reference_steps(config.env_id)
    seconds: dict[str, list[float]] = {"without": [], "with": []}
    for repeat in range(repeats):
        for kind in ("without", "with"):
            checkpoints = folder / f"checkpoints-{repeat}" if kind == "with" else None
            start = time.perf_counter()
            run_two_phase(config, demonstrations, references, checkpoints=checkpoints)
            seconds[kind].append(time.perf_counter() - start)
    median = {kind: statistics.median(values) for kind, values in seconds.items()}
    return {"repeats": repeats, "seconds": seconds, "median": median, "ratio": median["with"] / median["without"]}


def stop_resume_table(data: Path) -> str:
    """The docs' table (``benchmarks/tables.py``)."""
    result = json.loads((data / "stop-resume.json").read_text())
    run, cost = result["stop_and_resume"], result["checkpoint_cost"]
    lines = ["| | uninterrupted | stopped by SIGINT, then `--resume` |", "|---|---|---|"]
    for name in COMPARED:
        ours, theirs = run["uninterrupted"][name], run["stopped_and_resumed"][name]
        verdict = "identical" if ours == theirs else "DIFFERENT"
        lines.append(f"| `{name}` sha256 | `{ours[:16]}…` | `{theirs[:16]}…` ({verdict}) |")
    lines += [
        f"| wall time | {run['uninterrupted_seconds']:.1f} s | {run['stopped_and_resumed_seconds']:.1f} s |",
        "",
        f"The stop: exit status {run['stopped_exit_status']}, {run['stop_message_lines']} line on stderr, the newest "
        f"checkpoint `{run['checkpoint_at_stop']}`:",
        "",
        f"> {run['stop_message']}",
        "",
        f"Checkpoints' cost (learning and trials of the main job, median of {cost['repeats']}, alternating): "
        f"{cost['median']['with']:.1f} s with a checkpoint at every episode's end against "
        f"{cost['median']['without']:.1f} s without, × {cost['ratio']:.2f}.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-after", type=int, default=70, help="learning episodes checkpointed before SIGINT")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of the checkpoint-cost timing")
    parser.add_argument("--results", type=Path, help="docs/results: write the data and the table there")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="sb3-pwcq-stop-resume-") as folder:
        result = {
            "stop_and_resume": stop_and_resume(Path(folder) / "run", args.stop_after),
            "checkpoint_cost": checkpoint_cost(args.repeats, Path(folder)),
            "cpus": os.cpu_count(),
        }
    generator = "benchmarks/cost/stop_resume.py:stop_resume_table"
    print(publish(result, "stop-resume.json", "stop-resume.md", generator, args.results))


if __name__ == "__main__":
    main()

"""The Figure 2 grid: both backends give the same per-run CSVs; the files are written; an interrupted or
failed grid resumes to the same CSVs, skipping what finished and rerunning what changed."""

from __future__ import annotations

import csv
import os
import re
from collections import Counter
from pathlib import Path

import pytest

from sb3_pwcq import reproduce, stats
from sb3_pwcq.protocol import ExploitationTrial
from sb3_pwcq.reproduce import ABLATIONS, LABELS, fault_learning_episode, main
from sb3_pwcq.scaleout import Grid, JobFailure, JobsFailed, ResultStore, replacing, run_grid

TINY = [
    "--algos",
    "q",
    "pwcqlb",
    "--seeds",
    "0",
    "1",
    "--envs",
    "OmniRobotGoToBall-v0",
    "--demo-episodes",
    "2",
    "--episodes",
    "4",
    "--exploit-every",
    "2",
    "--reference-episodes",
    "2",
    "--workers",
    "2",
    "--no-progress",
    "--bootstrap-reps",
    "200",
]


def square(job: dict) -> int:
    return job["x"] ** 2


@pytest.mark.slow  # a local process pool: spawned workers import the package
def test_run_grid_keeps_job_order_on_every_backend() -> None:
    jobs = [{"x": x} for x in range(7)]
    assert run_grid(square, jobs, backend="serial", show_progress=False) == [x * x for x in range(7)]
    assert run_grid(square, jobs, backend="local", workers=2, show_progress=False) == [x * x for x in range(7)]
    with pytest.raises(ValueError, match="backend"):
        run_grid(square, jobs, backend="slurm")


def worker_pid(job: dict) -> int:
    return os.getpid()


@pytest.mark.slow  # a local process pool: spawned workers import the package
def test_a_grid_keeps_its_workers_for_every_stage() -> None:
    with Grid("local", workers=1, show_progress=False) as grid:
        first = grid.map(worker_pid, [{}], "first")
        second = grid.map(worker_pid, [{}, {}], "second")
    assert len(set(first + second)) == 1 and first[0] != os.getpid()


def test_a_grid_must_be_entered_and_a_failed_start_leaves_no_live_display() -> None:
    with pytest.raises(RuntimeError, match="context manager"):
        Grid("serial", show_progress=False).map(square, [{"x": 1}])
    grid = Grid("local", workers=0)
    with pytest.raises(ValueError, match="max_workers must be greater than 0"), grid:
        pass
    assert not grid._progress.live.is_started


@pytest.mark.slow  # a Figure 2 grid with its ablations, on local and ray workers
def test_local_and_ray_backends_give_identical_runs(tmp_path) -> None:
    pytest.importorskip("ray")
    main([*TINY, "--backend", "local", "--out", str(tmp_path / "local")])
    main([*TINY, "--backend", "ray", "--out", str(tmp_path / "ray")])
    local_runs = sorted((tmp_path / "local" / "runs").glob("*.csv"))
    assert [p.name for p in local_runs] == sorted(p.name for p in (tmp_path / "ray" / "runs").glob("*.csv"))
    assert len(local_runs) == 2 * 2 + len(ABLATIONS) * 2  # 2 algorithms x 2 seeds, plus the ablations x 2 seeds
    for path in local_runs:
        assert path.read_bytes() == (tmp_path / "ray" / "runs" / path.name).read_bytes(), path.name
    for name in OUTPUTS:
        assert (tmp_path / "local" / name).stat().st_size > 0
    table = (tmp_path / "local" / "table.md").read_text()
    assert "PWC-Q_LB" in table and "Ablations" in table and LABELS["pwcqlb-no-demos"] in table


OUTPUTS = (
    "figure2.png",
    "table.md",
    "aggregate.csv",
    "trials.csv",
    "starts.csv",
    "performance_profile.png",
    "intervals-OmniRobotGoToBall-v0.png",
)


@pytest.mark.slow  # a Figure 2 grid (2 algorithms x 2 seeds) and its intervals
def test_the_tables_carry_intervals_from_the_runs(tmp_path) -> None:
    """table.md's IQM and CI columns and aggregate.csv's bounds are the stats module's numbers for these runs."""
    out = tmp_path / "grid"
    main([*IN_PROCESS, "--out", str(out)])
    table = (out / "table.md").read_text()
    assert "last-10 IQM [95 % CI]" in table and "P(PWC-Q_LB better): late 200-step rate" in table
    rows = {row["name"]: row for row in csv.DictReader((out / "aggregate.csv").open())}
    assert set(rows) == {"q", "pwcqlb"} and rows["q"]["p_better"] == "pwcqlb" and rows["pwcqlb"]["p_better"] == ""
    trials = list(csv.DictReader((out / "trials.csv").open()))
    for name, row in rows.items():
        curves = [[int(t["steps"]) for t in trials if t["name"] == name and t["seed"] == str(seed)] for seed in (0, 1)]
        early = [
            sum(int(t["learning_episodes"]) <= 50 for t in trials if t["name"] == name and t["seed"] == str(seed))
            for seed in (0, 1)
        ]
        summary = stats.summarize(stats.RunScores.from_curves(curves, early), {}, reps=200)
        assert float(row["iqm_value"]) == round(summary.iqm.value, 6)
        assert (float(row["iqm_low"]), float(row["iqm_high"])) == (
            round(summary.iqm.low, 6),
            round(summary.iqm.high, 6),
        )
        assert f"| {LABELS[name]} | 2 | {summary.iqm.format()} | {summary.mean.format()} |" in table
        assert row["gap_value"] != ""  # the references are measured


def without_wall_clock(table: str) -> str:
    """table.md without its wall-clock figures: the grid's wall time and each row's seconds per run."""
    lines = [re.sub(r"wall \d+ s.*", "wall", line) for line in table.splitlines()]
    lines = [re.sub(r"\| [\d.]+ \|$", "|", line) if line.startswith("| ") else line for line in lines]
    return "\n".join(line for line in lines if "read back from an earlier invocation" not in line)


def test_fault_episode_counts_resets_and_trials() -> None:
    assert fault_learning_episode(2, 5) == 2  # learning episode 1 runs in the env's 2nd episode
    # from the 101st env episode: 2 + (L − 1) + ⌊(L − 1) / 5⌋ ≥ 101 first holds at L = 84
    assert fault_learning_episode(100, 5) == 84


# ----------------------------------------------------------------------------- grids that lose nothing
def fails_on_two(job: dict) -> int:
    if job["x"] == 2:
        raise ValueError("no twos")
    return job["x"] ** 2


def x_key(job: dict) -> str:
    return f"x{job['x']}"


def test_a_store_skips_jobs_finished_with_the_same_config(tmp_path) -> None:
    store, seen = ResultStore(tmp_path, key=x_key), []

    def square_seen(job: dict) -> int:  # the serial backend runs in this process: a closure can count
        seen.append(job["x"])
        return job["x"] ** 2

    jobs = [{"x": x} for x in range(4)]
    with Grid("serial", show_progress=False) as grid:
        assert store.map(grid, square_seen, jobs) == [0, 1, 4, 9] and seen == [0, 1, 2, 3]
        seen.clear()
        assert store.map(grid, square_seen, jobs) == [0, 1, 4, 9] and seen == [] and store.skipped == 4
        (tmp_path / "x1.json").write_text('{"config": {"x"')  # a record cut short (not by the store)
        jobs[2] = {"x": 2, "power": 3}  # the same key with another config
        assert store.map(grid, square_seen, jobs) == [0, 1, 4, 9] and seen == [1, 2] and store.skipped == 2


@pytest.mark.slow  # a local process pool: spawned workers import the package
def test_a_failing_job_is_reported_and_does_not_cancel_the_others(tmp_path, capsys) -> None:
    store = ResultStore(tmp_path, key=x_key)
    with Grid("local", workers=2, show_progress=False) as grid:  # in worker processes, as a grid runs
        results = store.map(grid, fails_on_two, [{"x": x} for x in range(5)], "squares")
    failure = results.pop(2)
    assert results == [0, 1, 9, 16] and sorted(p.stem for p in tmp_path.glob("*.json")) == ["x0", "x1", "x3", "x4"]
    assert isinstance(failure, JobFailure) and failure.job == "x2" and failure.error == "ValueError: no twos"
    assert "fails_on_two" in failure.traceback and "squares: x2 failed" in capsys.readouterr().err
    assert str(JobsFailed([failure], 5, "squares")) == "1 of 5 squares failed:\n  x2: ValueError: no twos"


def test_replacing_never_leaves_a_half_written_file(tmp_path) -> None:
    path = tmp_path / "run.csv"
    path.write_text("old")
    with pytest.raises(KeyboardInterrupt, match="interrupted mid-write"), replacing(path) as temporary:
        temporary.write_text("half")
        raise KeyboardInterrupt("interrupted mid-write")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["run.csv"]
    with replacing(path) as temporary:
        temporary.write_text("new")
    assert path.read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["run.csv"]


#: 2 algorithms x 2 seeds in this process (the serial backend), so that the tests can count and break runs
IN_PROCESS = [*TINY[: TINY.index("--workers")], "--no-ablations", "--backend", "serial", "--no-progress"]


class Counted:
    """Counts what the grid computes (runs, recordings, reference measurements); makes chosen runs raise."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.calls: Counter = Counter()
        self.failing: set[tuple] = set()  # e.g. ("run_two_phase", "pwcqlb", 1), ("reference_steps",)
        for name in ("run_two_phase", "record_demonstrations", "reference_steps"):
            monkeypatch.setattr(reproduce, name, self.counting(name, getattr(reproduce, name)))

    def counting(self, name: str, function):
        def counted(first, *args, **kwargs):
            what = (name, first.algo, first.seed) if name == "run_two_phase" else (name,)
            self.calls[what] += 1
            if what in self.failing:
                raise RuntimeError("the robot fell over")
            return function(first, *args, **kwargs)

        return counted


def csv_bytes(out: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted((out / "runs").glob("*.csv"))}


def mtimes(out: Path) -> dict[str, int]:
    """Of the files in OUT's folders (the top level's tables and figures are rewritten every time)."""
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.parent != out}


@pytest.mark.slow  # a Figure 2 grid, run four times
def test_an_interrupted_grid_resumes_to_the_same_csvs(tmp_path, monkeypatch) -> None:
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    main([*IN_PROCESS, "--out", str(whole)])
    counted = Counted(monkeypatch)
    counted.failing = {("run_two_phase", "pwcqlb", 1)}
    with pytest.raises(JobsFailed, match="pwcqlb on OmniRobotGoToBall-v0, seed 1: RuntimeError: the robot fell over"):
        main([*IN_PROCESS, "--out", str(resumed)])
    assert len(csv_bytes(resumed)) == 3 and "**Failed**" in (resumed / "table.md").read_text()

    # the rerun runs the failed run only: the other runs, the recordings and the references are read back
    counted.failing, counted.calls = set(), Counter()
    assert main([*IN_PROCESS, "--out", str(resumed)])["reused_runs"] == 3
    assert counted.calls == {("run_two_phase", "pwcqlb", 1): 1}
    assert csv_bytes(resumed) == csv_bytes(whole)
    # the reports do not depend on the order runs finished in, or on what was read back
    for name in ("aggregate.csv", "trials.csv", "performance_profile.png", "intervals-OmniRobotGoToBall-v0.png"):
        assert (resumed / name).read_bytes() == (whole / name).read_bytes(), name
    assert without_wall_clock((resumed / "table.md").read_text()) == without_wall_clock(
        (whole / "table.md").read_text()
    )

    # a cut-short CSV does not count as finished: that run runs again, to the same bytes; nothing else does
    cut = resumed / "runs" / "q-OmniRobotGoToBall-v0-s0.csv"
    cut.write_bytes(cut.read_bytes()[:40])
    before, counted.calls = mtimes(resumed), Counter()
    main([*IN_PROCESS, "--out", str(resumed)])
    assert counted.calls == {("run_two_phase", "q", 0): 1} and csv_bytes(resumed) == csv_bytes(whole)
    changed = {name for name, mtime in mtimes(resumed).items() if before.get(name) != mtime}
    assert changed == {
        "runs/q-OmniRobotGoToBall-v0-s0.csv",
        "exposure/q-OmniRobotGoToBall-v0-s0.csv",  # the run's exposure, written again with it (the same bytes)
        "records/runs/q-OmniRobotGoToBall-v0-s0.json",
    }


@pytest.mark.slow  # a Figure 2 grid, run three times
def test_a_run_whose_config_changed_runs_again(tmp_path, monkeypatch) -> None:
    out = tmp_path / "out"
    one = [*IN_PROCESS, "--algos", "q", "--seeds", "0", "--out", str(out)]  # later options win in argparse
    main(one)
    counted = Counted(monkeypatch)
    main([*one, "--episodes", "6"])
    assert counted.calls == {("run_two_phase", "q", 0): 1}  # the recording and the references still fit
    assert len((out / "runs" / "q-OmniRobotGoToBall-v0-s0.csv").read_text().splitlines()) == 1 + 3
    counted.calls = Counter()
    main([*one, "--episodes", "6", "--demo-episodes", "3"])  # another recording, so another run
    assert counted.calls == {("run_two_phase", "q", 0): 1, ("record_demonstrations",): 1}


def test_a_failed_reference_measurement_stops_the_grid_before_its_runs(tmp_path, monkeypatch) -> None:
    counted = Counted(monkeypatch)
    counted.failing = {("reference_steps",)}
    with pytest.raises(JobsFailed, match="the reference controllers on OmniRobotGoToBall-v0: RuntimeError"):
        main([*IN_PROCESS, "--out", str(tmp_path)])
    assert not any(what[0] == "run_two_phase" for what in counted.calls)
    recordings = sorted(p.name for p in (tmp_path / "records" / "prepare").glob("*.json"))
    assert recordings == ["demos-OmniRobotGoToBall-v0-s0.json", "demos-OmniRobotGoToBall-v0-s1.json"]


# ----------------------------------------------------------------------------- where the trials started
GO_TO_BALL = "OmniRobotGoToBall-v0"


def test_starts_round_trip_exactly_and_a_run_without_starts_writes_no_rows(tmp_path: Path) -> None:
    """Pins starts.csv: each start's floats read back bit for bit, in trial order; a run without "starts" is absent."""
    starts = [[250.0, 0.1], [123.456, -179.99998474121094], [1e-7, 45.0]]
    runs = [
        {"name": "q", "env": GO_TO_BALL, "seed": 3, "starts": starts},
        {"name": "pwcqlb", "env": GO_TO_BALL, "seed": 3},
    ]
    reproduce.write_starts(runs, tmp_path / "starts.csv")
    assert len((tmp_path / "starts.csv").read_text().splitlines()) == 1 + 3
    assert reproduce.read_starts(tmp_path / "starts.csv") == {("q", GO_TO_BALL, 3): starts}


def test_start_sector_edges() -> None:
    """Pins the sectors by |angle|: [0, 45) ahead, [45, 135) side, [135, 181) behind, either side of the robot."""
    ahead, side, behind = reproduce.START_SECTORS
    angles = [0.0, 44.99, -44.99, 45.0, -45.0, 134.99, 135.0, -135.0, 180.0, -180.0]
    expected = [ahead, ahead, ahead, side, side, side, behind, behind, behind, behind]
    assert [reproduce.start_sector(angle) for angle in angles] == expected


def grid_run(name: str, env: str, seed: int, trials: list[tuple[int, int, float]]) -> dict:
    """A run as ``run_job`` makes it: per trial ``(learning episodes, steps, the ball's angle at its start)``."""
    rows = [
        ExploitationTrial(i, episodes, steps, -float(steps), steps < 200, 40 * episodes).as_row()
        for i, (episodes, steps, _) in enumerate(trials, 1)
    ]
    return {"name": name, "env": env, "seed": seed, "demo_steps": 900, "total_env_steps": 5000,
            "wall_seconds": 1.5, "trials": rows, "starts": [[250.0, angle] for *_, angle in trials]}  # fmt: skip


def test_start_bearing_table_counts_late_trials_by_sector(tmp_path: Path) -> None:
    """Pins the per-sector "mean · timeouts / n" cells: trials after learning episode 50 only, this env's runs only,
    "—" for an empty sector, no row for an algorithm without runs."""
    runs = [
        grid_run("q", GO_TO_BALL, 0, [(50, 200, 170.0), (55, 100, 10.0), (60, 200, -90.0), (65, 120, -44.99)]),
        grid_run("q", GO_TO_BALL, 1, [(5, 200, 0.0), (55, 200, 135.0), (60, 150, -45.0)]),
        grid_run("pwcqlb", GO_TO_BALL, 0, [(50, 200, 100.0), (55, 80, 30.0), (60, 90, -20.0)]),
        grid_run("q", "OmniRobotGoToBallNonStationary-v0", 0, [(55, 200, 170.0), (60, 200, 0.0)]),
    ]
    folder = tmp_path / reproduce.FIGURE2_DATA[reproduce.ANY_BEARING_IDS]
    assert folder.name == "figure2"
    folder.mkdir()
    references = {env: {"sub_optimal": 150.0, "expert": 50.0} for env in reproduce.ANY_BEARING_IDS}
    reproduce.write_grid_data(runs, references, folder)
    lines = reproduce.start_bearing_table(tmp_path).splitlines()
    assert lines[0].startswith(f"`{GO_TO_BALL}`: the exploitation trials after learning episode 50")
    assert lines[4:] == [
        f"| {LABELS['q']} | 110.0 · 0 / 2 | 175.0 · 1 / 2 | 200.0 · 1 / 1 |",
        f"| {LABELS['pwcqlb']} | 85.0 · 0 / 2 | — | — |",
    ]


def test_an_ablation_that_sets_only_the_presets_own_values_is_not_run() -> None:
    """The kick-off ids' preset already replays in reverse, 10 passes: that ablation would repeat the preset."""
    from sb3_pwcq.reproduce import changes_the_preset as changes

    reverse = ABLATIONS["pwcqlb-reverse-replay"]
    assert not changes(reverse[1], reverse[0], "OmniRobotKickoff-v0")
    assert changes(reverse[1], reverse[0], "OmniRobotGoToBall-v0")
    assert changes(ABLATIONS["pwcqlb-no-demos"][1], "pwcqlb", "OmniRobotKickoff-v0")  # not a hyperparameter
    assert changes(ABLATIONS["pwcqlb-paper-exact"][1], "pwcqlb", "OmniRobotKickoff-v0")


def test_env_kwargs_are_in_a_run_s_key_and_only_then() -> None:
    """Runs under ``--env-kwargs`` never share a key with the committed ones, whose keys stay as they were."""
    from sb3_pwcq import fair_fight
    from sb3_pwcq.reproduce import run_key

    job = {"name": "pwcqlb", "config": {"env_id": "OmniRobotKickoff-v0", "seed": 3}}
    assert run_key(job) == "pwcqlb-OmniRobotKickoff-v0-s3"
    job["config"]["env_kwargs"] = {"speed_separation": True}
    assert run_key(job) == "pwcqlb-OmniRobotKickoff-v0+speed_separation=true-s3"
    job["config"]["env_kwargs"] = {"speed_separation": "reach", "actuator_noise": 0.1}  # a string bare: a file name
    assert run_key(job) == "pwcqlb-OmniRobotKickoff-v0+actuator_noise=0.1+speed_separation=reach-s3"
    plain = fair_fight.RunSpec("sac", 0, "1x", 1000, {})
    layer = fair_fight.RunSpec("sac", 0, "1x", 1000, {}, env_kwargs={"speed_separation": True})
    assert plain.key == "sac-1x-s0" and "env_kwargs" not in plain.config()
    assert layer.key == "sac-1x+speed_separation=true-s0" and layer.config()["env_kwargs"] == {"speed_separation": True}
    assert fair_fight.run_config(layer).env_kwargs == {"speed_separation": True}

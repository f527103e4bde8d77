"""``sb3-pwcq tune``: a tiny study on the robot resumes from its storage and prints a preset; list-valued
choices round-trip; a bad configuration is pruned; a killed study resumes; bad input is one line.

Most tests replace the two-phase run (:func:`sb3_pwcq.tune.run_seed`) by a cheap deterministic fake; the
robot runs for real in the end-to-end tests (2 learning episodes, seconds)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import optuna
import pytest
from optuna.trial import TrialState

from sb3_pwcq import tune
from sb3_pwcq.tune import Dimension, Protocol, hyperparameter_names, main, parse_dimension

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROBOT = "OmniRobotKickoff-v0"  # the CLI's default env
TINY_ROBOT = ["--seeds", "100", "--episodes", "2", "--demo-episodes", "2", "--exploit-every", "1", "--last", "2"]
#: the fake runs: no demonstrations to record, 10 exploitation trials per run
FAKE = ["--seeds", "100", "101", "102", "--episodes", "10", "--demo-episodes", "0", "--exploit-every", "1"]
STUDY = f"pwcqlb-{ROBOT}"


def fake_run(protocol: Protocol, hyperparameters: dict[str, Any], seed: int, demos: str) -> list[int]:
    """Steps of each exploitation trial, from the configuration and the seed alone."""
    steps = 20 + int(100 * hyperparameters.get("learning_rate", 0.5)) + seed % 3
    return [min(steps, 200)] * (protocol.episodes // protocol.exploit_every)


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """The fake run in place of the real one; the list collects every call's configuration and seed."""
    calls: list[dict[str, Any]] = []

    def run(protocol: Protocol, hyperparameters: dict[str, Any], seed: int, demos: str) -> list[int]:
        calls.append({**hyperparameters, "seed": seed})
        return fake_run(protocol, hyperparameters, seed, demos)

    monkeypatch.setattr(tune, "run_seed", run)
    return calls


def load(out: Path, storage: str | None = None) -> optuna.Study:
    return optuna.load_study(study_name=STUDY, storage=tune.open_storage(storage or f"sqlite:///{out / 'study.db'}"))


def snippet_of(stdout: str) -> str:
    """The preset snippet main printed: from its first comment line to the line before "(written to"."""
    text = stdout[stdout.index("# sb3-pwcq tune") :]
    return text[: text.index("(written to")].strip() + "\n"


def as_record(trial: optuna.trial.FrozenTrial) -> tuple:
    return trial.number, trial.state, trial.value, trial.params, trial.intermediate_values, trial.user_attrs


# ----------------------------------------------------------------------------- the robot, end to end
@pytest.mark.slow  # a study of two-phase runs on the robot
def test_a_tiny_study_on_the_robot_resumes_from_its_storage_and_prints_a_preset(tmp_path, capsys) -> None:
    first = main(["--trials", "2", *TINY_ROBOT, "--out", str(tmp_path)])
    assert first["ran"] == 2 and (tmp_path / "demos" / f"{ROBOT}-s100.npz").is_file()
    before = [as_record(t) for t in load(tmp_path).trials]
    recording = (tmp_path / "demos" / f"{ROBOT}-s100.npz").stat().st_mtime_ns
    capsys.readouterr()

    second = main(["--trials", "3", *TINY_ROBOT, "--out", str(tmp_path)])
    trials = load(tmp_path).trials
    assert second["ran"] == 1 and len(trials) == 3
    assert [as_record(t) for t in trials[:2]] == before  # the first two are untouched
    assert trials[2].state == TrialState.COMPLETE and trials[2].params != trials[0].params  # not a redraw
    assert (tmp_path / "demos" / f"{ROBOT}-s100.npz").stat().st_mtime_ns == recording  # recorded once

    printed = snippet_of(capsys.readouterr().out)
    assert printed == (tmp_path / "best_preset.toml").read_text() == second["preset"]
    hyperparameters = tomllib.loads(printed)["hyperparameters"]
    assert set(hyperparameters) <= set(hyperparameter_names("pwcqlb"))
    assert hyperparameters == load(tmp_path).best_trial.user_attrs["hyperparameters"]
    assert isinstance(hyperparameters["exploration_delta"], list)  # decoded, not Optuna's JSON text


@pytest.mark.slow  # a study of two-phase runs in two spawned workers
def test_two_workers_share_one_study(tmp_path) -> None:
    result = main(["--trials", "3", *TINY_ROBOT, "--workers", "2", "--out", str(tmp_path)])
    trials = load(tmp_path).trials
    assert result["ran"] == len(trials) >= 3  # two workers reading the count at once may run one more
    assert all(t.state == TrialState.COMPLETE for t in trials)
    assert all(t.user_attrs["worker"]["pid"] != os.getpid() for t in trials)  # in the spawned workers


# ----------------------------------------------------------------------------- with the fake run
@pytest.mark.slow  # studies whose reports bootstrap intervals
def test_the_same_command_continues_rather_than_adds_and_is_deterministic(tmp_path, fake) -> None:
    main(["--trials", "2", *FAKE, "--out", str(tmp_path / "a")])
    assert main(["--trials", "2", *FAKE, "--out", str(tmp_path / "a")])["ran"] == 0
    main(["--trials", "2", *FAKE, "--out", str(tmp_path / "b")])
    assert [t.params for t in load(tmp_path / "a").trials] == [t.params for t in load(tmp_path / "b").trials]
    trial = load(tmp_path / "a").trials[0]
    assert list(trial.user_attrs["seed_last_means"]) == ["100", "101", "102"]
    assert trial.value == pytest.approx(sum(trial.user_attrs["seed_last_means"].values()) / 3)
    assert trial.user_attrs["timeouts_after_trial_10"] == {"100": 0, "101": 0, "102": 0}


@pytest.mark.slow  # studies whose reports bootstrap intervals
def test_a_journal_file_storage_resumes_too(tmp_path, fake) -> None:
    journal = tmp_path / "study.log"
    main(["--trials", "2", *FAKE, "--out", str(tmp_path), "--storage", str(journal)])
    main(["--trials", "3", *FAKE, "--out", str(tmp_path), "--storage", str(journal)])
    assert len(load(tmp_path, str(journal)).trials) == 3 and not (tmp_path / "study.db").exists()


@pytest.mark.slow  # a study whose report bootstraps intervals
def test_list_valued_choices_round_trip(tmp_path, fake) -> None:
    dimension = parse_dimension("exploration_delta", {"choices": [[1, 1, 1], [2, 1, 2], "[1, 1, 1]"]})
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    drawn = [dimension.suggest(study.ask()) for _ in range(30)]
    assert {repr(value) for value in drawn} == {"[1, 1, 1]", "[2, 1, 2]", "'[1, 1, 1]'"}  # a list ≠ its text
    assert all(isinstance(study.trials[i].params["exploration_delta"], str) for i in range(30))  # Optuna's form

    main(["--trials", "3", *FAKE, "--out", str(tmp_path)])
    deltas = {tuple(call["exploration_delta"]) for call in fake}
    assert deltas <= {(1, 1, 1), (1, 1, 2), (2, 1, 2), (2, 2, 2)}  # the algorithm got lists of the preset's
    best = load(tmp_path).best_trial
    written = tomllib.loads((tmp_path / "best_preset.toml").read_text())["hyperparameters"]
    assert written["exploration_delta"] == best.user_attrs["hyperparameters"]["exploration_delta"]


@pytest.mark.slow  # a study whose report bootstraps intervals
def test_a_clearly_bad_configuration_is_pruned_after_its_first_seed(tmp_path, fake) -> None:
    space = tmp_path / "space.toml"
    space.write_text("[tune.space]\nlearning_rate = { choices = [0.1, 1.5] }\n")  # 0.1: 30 steps, 1.5: 170
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 'study.db'}", study_name=STUDY)
    for learning_rate in (0.1, 1.5, 0.1, 1.5):  # a good one first, so that the bad ones have a median to lose to
        study.enqueue_trial({"learning_rate": learning_rate})
    main(["--trials", "4", *FAKE, "--space", str(space), "--startup-trials", "1", "--out", str(tmp_path)])
    trials = load(tmp_path).trials
    assert [t.state for t in trials] == [TrialState.COMPLETE, TrialState.PRUNED] * 2
    assert [list(t.intermediate_values) for t in trials] == [[0, 1, 2], [0]] * 2  # pruned after one seed
    assert len(fake) == 3 + 1 + 3 + 1
    assert trials[1].user_attrs["seed_last_means"] == {"100": 171}  # what it ran is recorded


@pytest.mark.slow  # a study in a subprocess, then one here
def test_a_trial_left_running_by_a_killed_process_is_failed_and_run_again(tmp_path, fake) -> None:
    arguments = ["--trials", "2", *FAKE, "--out", str(tmp_path)]
    tune.open_storage(f"sqlite:///{tmp_path / 'study.db'}")  # its tables now, not while the other process makes them
    hang = f"import time, sb3_pwcq.tune as t; t.run_seed = lambda *a: time.sleep(120); t.main({arguments!r})"
    process = subprocess.Popen([sys.executable, "-c", hang], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not (running := running_trials(tmp_path)):
            assert time.monotonic() < deadline and process.poll() is None, "the study never started a trial"
            time.sleep(0.2)
    finally:
        process.kill()
        process.wait()  # reaped: its pid is no longer a live process
    killed = running[0]

    result = main(arguments)
    trials = load(tmp_path).trials
    assert result["failed_dead"] == [killed.number] and trials[killed.number].state == TrialState.FAIL
    retry = trials[killed.number + 1]
    assert retry.user_attrs["retry_of"] == killed.number and retry.params == killed.params
    assert sum(t.state == TrialState.COMPLETE for t in trials) == 2


def running_trials(out: Path) -> list[optuna.trial.FrozenTrial]:
    """The study's running trials that have recorded their worker and sampled their configuration (empty before
    the study exists): a trial caught earlier would be killed before it has parameters to queue again."""
    try:
        trials = load(out).get_trials(states=(TrialState.RUNNING,))
    except KeyError:  # no study yet
        return []
    return [t for t in trials if "worker" in t.user_attrs and "hyperparameters" in t.user_attrs]


@pytest.mark.slow  # a study whose report bootstraps intervals
def test_the_snippet_is_toml_of_the_algorithms_hyperparameters(tmp_path, fake, capsys) -> None:
    result = main(["--trials", "3", *FAKE, "--algo", "qlb", "--out", str(tmp_path)])
    printed = snippet_of(capsys.readouterr().out)
    assert printed == (tmp_path / "best_preset.toml").read_text() == result["preset"]
    hyperparameters = tomllib.loads(printed)["hyperparameters"]
    study = optuna.load_study(study_name=f"qlb-{ROBOT}", storage=f"sqlite:///{tmp_path / 'study.db'}")
    assert hyperparameters == study.best_trial.user_attrs["hyperparameters"]
    assert set(hyperparameters) <= set(hyperparameter_names("qlb"))


@pytest.mark.parametrize(
    ("arguments", "space", "expected"),
    [
        (["--algo", "nope"], None, "argument --algo: invalid choice: 'nope' (choose from 'q', 'qhat'"),
        (["--algo", "sac", "--demo-episodes", "3"], None, "--demo-episodes 3: sac learns without a recording"),
        (["--env", "NoSuchEnv-v0"], None, "--env NoSuchEnv-v0 is not a registered"),
        (["--last", "20"], None, "--last 20: a run has only 10 exploitation trials"),
        (["--seeds", "1", "1"], None, "distinct"),
        (["--storage", "study.txt"], None, "--storage study.txt: give a database URL"),
        (["--workers", "0"], None, "--workers 0 is out of range"),
        ([], "[hyperparameters]\ngamma = 0.9\n", "has no [tune.space] table"),
        ([], "[tune.space]\nlearning_rat = { low = 0.1, high = 0.5 }\n", "learning_rat is not a hyperparameter"),
        ([], "[tune.space]\nlearning_rate = { low = 0.0, high = 0.5, log = true }\n", "log = true needs low > 0"),
        ([], "[tune.space]\nexploration_final_eps = { low = 0.0, high = 1.5 }\n", "must lie in [0, 1]"),
        ([], "[tune.space]\ndemo_epochs = { low = 1, high = 4 }\n", "demo_epochs=1.0"),  # forgot int = true
        ([], "[tune.space]\nvisit_decay = { choices = [] }\n", "non-empty"),
    ],
)
def test_bad_input_is_one_line_before_any_work(tmp_path, capsys, fake, arguments, space, expected) -> None:
    if space is not None:
        (tmp_path / "space.toml").write_text(space)
        arguments = [*arguments, "--space", str(tmp_path / "space.toml")]
    with pytest.raises(SystemExit, match=r"^2$") as exit_info:  # str(SystemExit(2)) is its code
        main([*FAKE, *arguments, "--out", str(tmp_path / "out")])
    error = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2 and len(error) == 1 and error[0].startswith("sb3-pwcq tune: error: ")
    assert expected in error[0] and not fake and not (tmp_path / "out").exists()


@pytest.mark.slow  # a study whose report bootstraps intervals
def test_a_deep_learner_is_tuned_over_the_list_s_space(tmp_path, fake) -> None:
    from sb3_pwcq.learners import CONTINUOUS, LEARNERS

    result = main(["--algo", "sac", "--env", CONTINUOUS, *FAKE, "--trials", "2", "--out", str(tmp_path)])
    trials = result["study"].get_trials(states=(TrialState.COMPLETE,))
    assert len(trials) == 2 and all(set(t.user_attrs["hyperparameters"]) == set(LEARNERS["sac"].space) for t in trials)
    assert len(fake) == 2 * 3 and "train --algo sac with --set" in result["preset"]


def test_train_and_tune_name_the_same_twelve_learners(capsys) -> None:
    from sb3_pwcq import cli
    from sb3_pwcq.learners import LEARNERS

    named = []
    for command in (lambda: cli.main(["train", "--algo", "nope"]), lambda: main(["--algo", "nope"])):
        with pytest.raises(SystemExit, match=r"^2$"):
            command()
        (line,) = capsys.readouterr().err.strip().splitlines()
        named.append(line.partition("(choose from ")[2].rstrip(")").replace("'", "").split(", "))
    assert named[0] == named[1] == list(LEARNERS) and len(LEARNERS) == 12


def test_an_env_whose_preset_has_no_search_space_names_the_fix(capsys, tmp_path) -> None:
    with pytest.raises(SystemExit, match=r"^2$"):
        main(["--env", "CartPole-v1", "--demo-episodes", "0", "--out", str(tmp_path)])
    assert "has no preset, so no search space; pass --preset FILE.toml or --space FILE.toml" in capsys.readouterr().err


def test_resuming_with_another_protocol_is_refused(tmp_path, fake, capsys) -> None:
    main(["--trials", "1", *FAKE, "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match=r"^2$"):
        main(["--trials", "2", *FAKE, "--episodes", "20", "--out", str(tmp_path)])
    assert "was run with --episodes 10 (this command: --episodes 20)" in capsys.readouterr().err
    assert len(load(tmp_path).trials) == 1


def test_dimensions_check_their_ranges() -> None:
    assert parse_dimension("demo_epochs", {"low": 1, "high": 30, "log": True, "int": True}) == Dimension(
        "demo_epochs", low=1, high=30, log=True, integer=True
    )
    for entry, message in [
        ({"low": 0.5, "high": 0.1}, "low ≤ high"),
        ({"low": 0.1}, "give low and high"),
        ({"low": 0.1, "high": 0.5, "spread": 2}, "give low and high"),
        ({"low": 0.1, "high": 0.5, "int": True}, "integers"),
        ({"choices": [1], "low": 0}, "alone"),
        (0.3, "give a table"),
    ]:
        with pytest.raises(ValueError, match=message):
            parse_dimension("x", entry)


# ----------------------------------------------------------------------------- the fair fight's budgeted studies
@pytest.mark.slow  # studies of DQN learning runs
def test_a_budgeted_study_writes_the_winner_as_zoo_yaml_and_resumes_to_the_trial_count(tmp_path: Path) -> None:
    """The fair fight's protocol (a deep learner at an equal env-step budget) through ``sb3-pwcq tune``."""
    import yaml

    from sb3_pwcq import tuned
    from sb3_pwcq.learners import KICKOFF, LEARNERS

    common = ["--algo", "dqn", "--env", KICKOFF, "--seeds", "100", "--budget", "1200", "--study-name", "baselines-dqn"]
    common += ["--storage", str(tmp_path / "studies.jsonl"), "--out", str(tmp_path), "--write-yaml", str(tmp_path)]
    main([*common, "--trials", "2"])
    data = yaml.safe_load((tmp_path / "baselines_dqn.yml").read_text())
    record = data["tuning"][KICKOFF]
    assert record["trials"] == 2 and record["seeds"] == [100] and record["budget"] == 1200
    assert record["study"] == "baselines-dqn" and record["complete"] + record["pruned"] == 2
    assert set(record["hyperparameters"]) == set(LEARNERS["dqn"].space)
    assert data[KICKOFF] == tuned.zoo_entry(LEARNERS["dqn"], record["hyperparameters"], 1200)  # what rl-zoo3 reads
    assert "2 trials" in (tmp_path / "baselines_dqn.yml").read_text().split("\n")[1]
    assert tuned.read_tuned("dqn", tmp_path / "baselines_dqn.yml") == record
    again = main([*common, "--trials", "3"])  # the journal file keeps the study: one more trial
    assert len(again["study"].trials) == 3
    assert yaml.safe_load((tmp_path / "baselines_dqn.yml").read_text())["tuning"][KICKOFF]["trials"] == 3


def test_the_fair_fight_s_committed_studies_continue_with_their_protocol(tmp_path: Path, capsys) -> None:
    """``docs/results/data/baselines/tune-studies.jsonl`` (made before this tuner took the deep learners): the same
    command finds its 20 trials and rewrites the committed YAML's record as it is; another budget is refused."""
    import shutil

    import yaml

    from sb3_pwcq.learners import CONTINUOUS

    committed = Path(__file__).parents[1] / "docs" / "results" / "data" / "baselines" / "tune-studies.jsonl"
    storage = tmp_path / "tune-studies.jsonl"
    shutil.copy(committed, storage)
    common = ["--algo", "sac", "--env", CONTINUOUS, "--seeds", "100", "--trials", "20", "--storage", str(storage)]
    common += ["--study-name", "baselines-sac", "--out", str(tmp_path)]
    result = main([*common, "--budget", "27860", "--write-yaml", str(tmp_path)])
    assert result["ran"] == 0
    ours = yaml.safe_load((tmp_path / "baselines_sac.yml").read_text())
    shipped = yaml.safe_load((Path(__file__).parents[1] / "sb3_pwcq/zoo_hyperparams/baselines_sac.yml").read_text())
    del ours["tuning"][CONTINUOUS]["storage"], shipped["tuning"][CONTINUOUS]["storage"]
    assert ours == shipped
    with pytest.raises(SystemExit, match=r"^2$"):
        main([*common, "--budget", "27000"])
    assert "is the fair fight's, run with" in capsys.readouterr().err


class FakeReportTrial:
    """What the reporter calls of an Optuna trial: ``report`` (recorded) and ``should_prune`` (scripted)."""

    def __init__(self, prune_at: int | None = None, **user_attrs: Any) -> None:
        self.reports: list[tuple[float, int]] = []
        self.prune_at, self.user_attrs = prune_at, user_attrs

    def report(self, value: float, step: int) -> None:
        self.reports.append((value, step))

    def should_prune(self) -> bool:
        return self.reports[-1][1] == self.prune_at


def test_a_budgeted_run_is_compared_at_each_tenth_of_its_budget_not_at_a_trial_index() -> None:
    from types import SimpleNamespace

    from sb3_pwcq.tune import Objective, TuneSpec

    protocol = Protocol(ROBOT, "dqn", (100, 101), 1000, 0, 5, 10, budget=1000)
    objective = Objective(TuneSpec(protocol, (), "", "s", 1, 0, 0, {}))
    trial = FakeReportTrial()
    report = objective.reporter(trial, 1, {"100": 150.0})  # the second seed; the first one's value done
    run = SimpleNamespace(budget=1000, env_steps=0, trials=[])
    for env_steps, steps in [(90, 200), (150, 200), (180, 100), (450, 50), (990, 30), (1000, 20)]:
        run.env_steps, run.trials = env_steps, [*run.trials, SimpleNamespace(steps=steps)]
        report(run)
    # a report at the first trial past tenths 1, 4 and 9 (10/10 is the run's end: its value, never pruned)
    assert [step for _, step in trial.reports] == [101_000, 104_000, 109_000]
    assert trial.reports[0][0] == (150.0 + (200 + 200) / 2) / 2  # at 150 env steps: 2 trials
    pruning = objective.reporter(FakeReportTrial(prune_at=4_000), 0, {})
    run.env_steps = 120
    pruning(run)
    run.env_steps = 400
    with pytest.raises(optuna.TrialPruned, match="4/10 of its budget"):
        pruning(run)
    rerun = objective.reporter(FakeReportTrial(prune_at=4_000, rerun_of=3), 0, {})
    run.env_steps = 400
    rerun(run)  # reported, not pruned: a rerun runs in full


def test_trials_pruned_at_a_greedy_trials_index_are_rerun_in_full_once(tmp_path: Path) -> None:
    from sb3_pwcq.tune import counted, pruned_at_trial_index, rerun_pruned_at_trial_index

    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}", study_name="s")
    distribution = optuna.distributions.FloatDistribution(0.0, 1.0)
    old, new, complete = (0.1, [5, 16], "PRUNED"), (0.2, [3000], "PRUNED"), (0.3, [23], "COMPLETE")
    for x, steps, state in [old, new, complete, (0.4, [23, 100_016], "PRUNED"), (0.5, [102_000], "PRUNED")]:
        values = {step: 200.0 for step in steps}
        study.add_trial(
            optuna.trial.create_trial(
                params={"x": x},
                distributions={"x": distribution},
                intermediate_values=values,
                state=TrialState[state],
                value=200.0 if state == "COMPLETE" else None,
            )
        )
    assert [t.number for t in pruned_at_trial_index(study)] == [0, 3]  # on the first seed or a later one
    assert counted(study, budgeted=True) == 3 and counted(study) == 5  # trials 0 and 3 no longer count
    assert rerun_pruned_at_trial_index(study) == [0, 3]
    assert rerun_pruned_at_trial_index(study) == []  # queued once
    waiting, _ = study.get_trials(states=(TrialState.WAITING,))
    assert waiting.system_attrs["fixed_params"] == {"x": 0.1} and waiting.user_attrs == {"rerun_of": 0}

"""Every code block of ``docs/own_robot.md``, run as a robot owner would: a package ``my_pkg`` in a folder of its
own outside the repository (the page's files, with ``tests/own_robot/hardware.py`` playing the robot's own
calls), the commands launched from that folder with no ``PYTHONPATH``.

The runs are shortened (episodes, the control period) and a Ctrl-C comes in the middle of the first one; the
page's numbers at full length are measured by the command it names, not here.
"""

from __future__ import annotations

import ast
import csv
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "own_robot.md"
HARDWARE = Path(__file__).parent / "own_robot" / "hardware.py"
BIN = Path(sys.executable).parent
#: what the test shortens (a full run is the page's own command); each must be on the page
SHORTER = {
    "period_s=0.040": "period_s=0.002",
    "PERIOD_S = 0.040": "PERIOD_S = 0.002",
    "--demo-episodes 60": "--demo-episodes 6",
    "--episodes 150": "--episodes 10",
    "episodes=150": "episodes=5",
    "recorder.n_episodes < 20": "recorder.n_episodes < 3",
    "path/to/sb3-pwcq": str(ROOT),
}

pytestmark = pytest.mark.slow  # whole (short) runs in subprocesses


def code_blocks(text: str) -> list[tuple[str, str]]:
    """The page's fenced blocks in order: (language, code)."""
    return [(m.group(1), m.group(2)) for m in re.finditer(r"```(\w+)\n(.*?)```", text, flags=re.S)]


def file_name(code: str) -> str | None:
    """A block whose first line is ``# path`` (or ``# path: what it is``) is that file; ``# path (...)`` is a
    part of one."""
    first = code.splitlines()[0]
    match = re.fullmatch(r"# ([\w/]+\.(?:py|toml))(?::.*)?", first)
    return match.group(1) if match else None


def shell(command: str, folder: Path, check: bool = True, **kwargs) -> subprocess.CompletedProcess:
    environment = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    environment["PATH"] = f"{BIN}{os.pathsep}{environment['PATH']}"
    done = subprocess.run(
        command, shell=True, cwd=folder, env=environment, capture_output=True, text=True, timeout=900, **kwargs
    )
    if check:
        assert done.returncode == 0, f"{command}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


def commands(code: str) -> list[str]:
    return [line for line in code.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def stop_in_the_middle(command: str, folder: Path) -> str:
    """Run ``command`` and SIGINT it once learning has begun, as an operator's Ctrl-C; its last line."""
    environment = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    environment["PATH"] = f"{BIN}{os.pathsep}{environment['PATH']}"
    argv = shlex.split(command.split("#")[0])
    process = subprocess.Popen(argv, cwd=folder, env=environment, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    latest = folder / "runs" / "r1" / "checkpoint" / "latest"
    deadline = time.monotonic() + 600
    while not (latest.is_file() and "episode-00003" in latest.read_text()):  # a few episodes learned
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.01)
    time.sleep(0.05)  # into the next episode
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 130, (out, err)
    return err.decode().strip().splitlines()[-1]


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_every_block_of_the_own_robot_page_runs(tmp_path: Path) -> None:
    text = PAGE.read_text()
    for long in SHORTER:
        assert long in text, f"the page no longer says {long!r}: update SHORTER"
        text = text.replace(long, SHORTER[long])
    folder = tmp_path / "my_robot"
    (folder / "my_pkg").mkdir(parents=True)
    (folder / "my_pkg" / "__init__.py").write_text("")
    shutil.copy(HARDWARE, folder / "my_pkg" / "hardware.py")
    blocks = code_blocks(text)
    trained = stopped = False
    for language, code in blocks:
        name = file_name(code)
        if language in ("python", "toml") and name is not None:
            (folder / name).write_text(code)
            if name.startswith("my_pkg/") or language == "toml":
                continue
            shell(f"python {name}", folder)  # a script of the page's: run it where it was written
        elif language == "python":  # a part of the robot's hardware module: the stand-in has the same keys
            keys = {k.value for node in ast.walk(ast.parse(code)) if isinstance(node, ast.Dict) for k in node.keys}
            stand_in = ast.parse(HARDWARE.read_text())
            ours = {
                k.value
                for node in ast.walk(stand_in)
                if isinstance(node, ast.Assign) and ast.unparse(node.targets[0]) == "NO_CONTACT"
                for k in node.value.keys
            }
            assert keys == ours
        else:
            for command in commands(code):
                if "--out runs/r1" in command and not stopped:
                    check_new_id_without_preset(command, folder)
                    last = stop_in_the_middle(command, folder)
                    assert "sb3-pwcq train --resume runs/r1" in last
                    check_e_stop_refuses_the_resume(folder)
                    stopped = True
                    continue
                resume = command.startswith("sb3-pwcq train --resume runs/r1")
                if resume:
                    (folder / "my_robot.toml").rename(folder / "my_robot.kept.toml")  # the run needs no file
                done = shell(command, folder)
                if resume:
                    (folder / "my_robot.kept.toml").rename(folder / "my_robot.toml")
                    check_the_resumed_run(folder, done.stdout)
                    trained = True
                if command.startswith("sb3-pwcq compare"):
                    beat = next(line for line in done.stdout.splitlines() if "beat the demonstrator" in line)
                    assert re.search(r"\d", beat) and "never" not in beat, beat
    assert trained and stopped
    assert (folder / "runs" / "r2" / "exploit.csv").is_file() and (folder / "runs" / "r3" / "exploit.csv").is_file()


def check_new_id_without_preset(command: str, folder: Path) -> None:
    """Without ``--preset`` a new id fails early with one line naming it: with nothing to record from, and with a
    recording the defaults would ignore."""
    bare = command.replace("--preset my_robot.toml ", "").replace("runs/r1", "runs/no-preset")
    done = shell(bare, folder, check=False)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "--preset" in done.stderr, done
    recording = folder / "recording.npz"
    shell(
        "python -c \"import gymnasium as gym, my_pkg.robot; from sb3_pwcq import collect_demonstrations; "
        "from my_pkg.controller import Teacher; env = gym.make('MyRobot-v0'); "
        f"collect_demonstrations(env, Teacher(env), 2, seed=0).save('{recording.name}')\"",
        folder,
    )
    bare = bare.replace("--demo-episodes 6", f"--demos {recording.name}")
    done = shell(bare, folder, check=False)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "--preset" in done.stderr, done
    assert not (folder / "runs" / "no-preset").exists()


def check_e_stop_refuses_the_resume(folder: Path) -> None:
    """With the e-stop pressed the resume exits with one line, and the robot gets no reset and no motion."""
    (folder / "e_stop_pressed").touch()
    before = (folder / "robot.log").read_text()
    done = shell("sb3-pwcq train --resume runs/r1", folder, check=False)
    assert done.returncode != 0 and "e-stop" in done.stderr and len(done.stderr.strip().splitlines()) == 1, done
    sent = (folder / "robot.log").read_text()[len(before) :].split()
    assert "reset" not in sent and "motion" not in sent, sent
    (folder / "e_stop_pressed").unlink()


def check_the_resumed_run(folder: Path, summary: str) -> None:
    """Every learning episode and trial of the uninterrupted run, plus the stopped episode's row."""
    out = folder / "runs" / "r1"
    exposure, trials = rows(out / "exposure.csv"), rows(out / "exploit.csv")
    assert len(trials) == 2  # --episodes 10 --exploit-every 5
    assert sum(row["kind"] == "learning" and row["stopped"] == "False" for row in exposure) == 10
    assert sum(row["kind"] == "trial" and row["stopped"] == "False" for row in exposure) == 2
    assert len(exposure) == 10 + 2 + 1 and sum(row["stopped"] == "True" for row in exposure) == 1
    record = json.loads((out / "run.json").read_text())
    assert record["config"]["preset"]["demonstrations"]["controller"] == "my_pkg.controller:Teacher"
    assert record["config"]["preset"]["hyperparameters"]["q_init"] == -100.0
    assert "the preset my_robot.toml: " in summary and "learning_rate" in summary
    assert "control period 2 ms" in summary
    assert set(json.loads((out / "references.json").read_text())) == {"demonstrator"}  # its teacher, measured

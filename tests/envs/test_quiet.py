"""pybullet's own output never reaches the user: not its ``pybullet build time: ...`` banner (printed from C
when the module is imported) nor the ``argv[0]=`` line (printed from C at every connect), whether the env is
made by ``gym.make``, the command line or a spawned worker process. Everything else still gets through.

Each check runs in a fresh interpreter, since pybullet prints its banner only on the first import in a
process, and reads that process's own stdout and stderr (pipes, so C buffers them as it does for a file).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

NOISE = ("pybullet build time", "argv[0]=")
ROOT = Path(__file__).resolve().parents[2]


def run_python(code: str, *args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    """Run ``code`` (or, with ``code=""``, ``python args...``) in a fresh interpreter; its output as text."""
    command = [sys.executable, *(["-c", textwrap.dedent(code)] if code else []), *args]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # Python buffers too, as usual
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env, check=False)


def assert_quiet(result: subprocess.CompletedProcess[str]) -> None:
    assert result.returncode == 0, result.stderr
    for stream, text in (("stdout", result.stdout), ("stderr", result.stderr)):
        for noise in NOISE:
            assert noise not in text, f"{noise!r} on {stream}:\n{text}"


def test_import_make_reset_step_is_quiet() -> None:
    result = run_python(
        """
        import ctypes, os, sys
        import gymnasium as gym
        import sb3_pwcq_envs

        print("python before", flush=True)
        for _ in range(2):  # a connect per env
            env = gym.make("OmniRobotGoToBall-v0")
            env.reset(seed=0)
            env.step(env.action_space.sample())
            env.close()
        env = sb3_pwcq_envs.OmniRobotGoToBallEnv()
        env.close()
        print("python after")
        print("python stderr", file=sys.stderr)
        os.write(1, b"fd 1 after\\n")
        os.write(2, b"fd 2 after\\n")
        libc = ctypes.CDLL(None)
        libc.printf(b"c stdout after\\n")
        libc.fflush(None)
        """
    )
    assert_quiet(result)
    # the descriptors are restored: Python's, raw and C output after the env's work is all there
    for line in ("python before", "python after", "fd 1 after", "c stdout after"):
        assert line in result.stdout
    for line in ("python stderr", "fd 2 after"):
        assert line in result.stderr


def test_silencing_restores_the_descriptors_when_the_body_raises() -> None:
    result = run_python(
        """
        import ctypes, os, sys
        from sb3_pwcq_envs.physics import native_output_silenced

        libc = ctypes.CDLL(None)
        print("python pending")  # still in Python's buffer (a pipe): flushed before, not swallowed
        libc.printf(b"c pending\\n")  # still in C's buffer (stdout is a pipe): flushed before, not swallowed
        try:
            with native_output_silenced():
                libc.printf(b"c hidden\\n")  # buffered by C: must be flushed into the null device
                os.write(1, b"fd 1 hidden\\n")
                os.write(2, b"fd 2 hidden\\n")
                raise RuntimeError("inside")
        except RuntimeError as error:
            print("caught", error)
        sys.stdout.flush()
        os.write(1, b"fd 1 shown\\n")
        os.write(2, b"fd 2 shown\\n")
        libc.printf(b"c shown\\n")
        libc.fflush(None)
        """
    )
    assert result.returncode == 0, result.stderr
    assert "hidden" not in result.stdout + result.stderr
    for line in ("python pending", "c pending", "caught inside", "fd 1 shown", "c shown"):
        assert line in result.stdout
    assert "fd 2 shown" in result.stderr


def test_a_closed_descriptor_is_left_alone() -> None:
    # a daemon may start without descriptor 2: silencing then must not hand its number to a copy of 1
    result = run_python(
        """
        import os
        os.close(2)
        from sb3_pwcq_envs.physics import Physics, native_output_silenced

        with native_output_silenced():
            print("body ran", flush=True)
        Physics().close()
        print("stdout still works")
        """
    )
    assert result.returncode == 0
    assert "body ran" in result.stdout and "stdout still works" in result.stdout


def test_spawned_worker_is_quiet() -> None:
    result = run_python(
        """
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        from tests.envs.test_quiet import make_reset_step

        if __name__ == "__main__":
            with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
                print("worker says", pool.submit(make_reset_step).result())
        """
    )
    assert_quiet(result)
    assert "worker says stepped" in result.stdout


def make_reset_step() -> str:
    """Run in a spawned worker by :func:`test_spawned_worker_is_quiet`."""
    import gymnasium as gym

    import sb3_pwcq_envs  # noqa: F401

    env = gym.make("OmniRobotGoToBall-v0")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
    return "stepped"


@pytest.mark.slow  # a subprocess CLI training run
def test_cli_train_is_quiet(tmp_path: Path) -> None:
    out = tmp_path / "run"
    arguments = ["train", "--algo", "pwcqlb", "--env", "OmniRobotGoToBall-v0", "--episodes", "1"]
    arguments += ["--demo-episodes", "1", "--exploit-every", "1", "--seed", "0", "--out", str(out), "--no-progress"]
    result = run_python("", "-m", "sb3_pwcq", *arguments)
    assert_quiet(result)
    assert (out / "model.zip").is_file()
    assert "wrote" in result.stdout

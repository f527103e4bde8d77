"""The dependency set: what the plain install resolves to imports, and a missing extra is named in one line."""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata

import pytest
from packaging.requirements import Requirement

from sb3_pwcq import cli, extras
from sb3_pwcq.extras import MissingExtra, missing_requirements, require_extra


def base_requirements(distribution: str) -> dict[str, Requirement]:
    """``distribution``'s requirements outside any extra, by name."""
    requirements = [Requirement(text) for text in metadata.requires(distribution) or []]
    return {r.name: r for r in requirements if r.marker is None or r.marker.evaluate({"extra": ""})}


@pytest.mark.slow  # a fresh interpreter importing rliable, arch and the grid
def test_rliable_imports_beside_the_installed_pandas_and_arch() -> None:
    """A fresh interpreter: rliable pulls arch.bootstrap in, which fails under a pandas it predates."""
    code = "import rliable.library, rliable.metrics, sb3_pwcq.stats, sb3_pwcq.reproduce"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    versions = {name: metadata.version(name) for name in ("rliable", "arch", "pandas")}
    assert result.returncode == 0, f"{versions} do not import together:\n{result.stderr[-2000:]}"


def test_the_pandas_bound_stands_exactly_while_rliable_holds_arch_below_8() -> None:
    """arch 7.x does not import under pandas 3 (arch 8.0.0 does): while rliable excludes arch 8, sb3-pwcq must
    exclude pandas 3 itself (the [test] extra's plotting stack holds pandas lower and would hide it); once
    rliable admits arch 8 the bound is needless and this says to drop it."""
    arch = base_requirements("rliable")["arch"]
    pandas = base_requirements("sb3-pwcq").get("pandas")
    if arch.specifier.contains("8.0.0"):
        assert pandas is None or pandas.specifier.contains("3.0.0"), (
            f"rliable now admits arch 8 ({arch}): drop the pandas bound ({pandas}) from pyproject.toml"
        )
    else:
        assert pandas is not None and not pandas.specifier.contains("3.0.0"), (
            f"rliable holds {arch}, whose 7.x releases fail to import under pandas 3: declare pandas<3"
        )
        assert pandas.specifier.contains(metadata.version("pandas"))


@pytest.fixture
def without(monkeypatch: pytest.MonkeyPatch):
    """``without(name, ...)``: those distributions look uninstalled to :mod:`sb3_pwcq.extras`."""

    def hide(*names: str) -> None:
        installed = metadata.version

        def version(name: str) -> str:
            if name in names:
                raise metadata.PackageNotFoundError(name)
            return installed(name)

        monkeypatch.setattr(extras.metadata, "version", version)

    return hide


def test_the_extras_requirements_come_from_the_package_metadata() -> None:
    assert [r.name for r in extras.extra_requirements("tune")] == ["optuna"]
    assert "ray" in [r.name for r in extras.extra_requirements("ray")]
    assert extras.extra_requirements("no-such-extra") == []
    assert missing_requirements("tune") == []  # the test install has it


def test_a_library_call_without_its_extra_raises_an_import_error_naming_it(without) -> None:
    without("minari")
    with pytest.raises(MissingExtra, match=r"Demonstrations.to_minari needs the \[minari\] extra .*minari is not "
                       r"installed.*pip install 'sb3-pwcq\[minari\]'"):
        require_extra("minari", "Demonstrations.to_minari")
    assert issubclass(MissingExtra, ImportError)


def test_a_version_the_extra_excludes_counts_as_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(extras.metadata, "version", lambda name: "0.1")
    assert missing_requirements("tune") == ["optuna 0.1 is installed, it needs >=3.6"]


def test_tune_without_optuna_is_one_line_with_exit_status_2(without, tmp_path, capsys) -> None:
    without("optuna")
    with pytest.raises(SystemExit) as stop:
        cli.main(["tune", "--trials", "1", "--out", str(tmp_path / "Y")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err == (
        "sb3-pwcq tune: error: needs the [tune] extra (optuna is not installed): pip install 'sb3-pwcq[tune]'\n"
    )
    assert not (tmp_path / "Y").exists()  # before any work


def test_reproduce_on_ray_without_ray_is_one_line(without, tmp_path, capsys) -> None:
    without("ray")
    with pytest.raises(SystemExit) as stop:
        cli.main(["reproduce", "--backend", "ray", "--out", str(tmp_path / "X")])
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip().endswith("pip install 'sb3-pwcq[ray]' (or use --backend local).")


# the zoo one: a fresh interpreter importing SB3 and the package before it refuses
@pytest.mark.parametrize("module", [pytest.param("sb3_pwcq.zoo", marks=pytest.mark.slow), "sb3_pwcq.tune"])
def test_a_module_entry_point_without_its_extra_is_one_line_and_no_traceback(module: str) -> None:
    """``python -m sb3_pwcq.zoo`` / ``.tune`` in a fresh interpreter where its packages look uninstalled."""
    hidden = ("rl_zoo3", "optuna")
    code = (
        "import runpy, sys; from importlib import metadata; installed = metadata.version\n"
        "def version(name):\n"
        f"    if name in {hidden!r}: raise metadata.PackageNotFoundError(name)\n"
        "    return installed(name)\n"
        f"metadata.version = version; sys.argv = [{module!r}, 'train']\n"
        f"runpy.run_module({module!r}, run_name='__main__', alter_sys=True)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    extra = module.rpartition(".")[2]
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"python -m {module}: error: needs the [{extra}] extra")
    assert lines[0].endswith(f"pip install 'sb3-pwcq[{extra}]'")

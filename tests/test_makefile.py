"""`make install` rebuilds a venv that runs another Python than the PYTHON asked for, and does
nothing when nothing changed; `make install-cuda` adds the CUDA build of the pinned jax, which
`make install` never does (checked with `make -n` on a fake venv: nothing is installed)."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).parents[1]
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")


def fake_python(path: Path, version: str) -> Path:
    """A stand-in interpreter that answers the Makefile's version probe with `version`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"#!/bin/sh\necho {version}\n")
    path.chmod(0o755)
    return path


def make_install(
    venv: Path, *args: str, dry: bool = True, target: str = "install"
) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHON", "MAKEFLAGS", "MAKELEVEL")}
    env.pop("CUDA", None)  # the Makefile's own default, whatever the caller's shell holds
    env.update(LC_ALL="C", LANG="C")  # make's messages in English, whatever the user's locale
    argv = ["make", *(["-n"] if dry else []), target, f"VENV={venv}", *args]
    return subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True)


def dry_install(venv: Path, *args: str) -> str:
    done = make_install(venv, *args)
    return done.stdout + done.stderr


@pytest.fixture
def venv_311(tmp_path) -> Path:
    venv = tmp_path / "venv"
    fake_python(venv / "bin" / "python", "3.11")
    (venv / ".installed").touch()  # newer than pyproject.toml and constraints.txt
    return venv


def test_install_rebuilds_a_venv_of_another_python(tmp_path, venv_311):
    py312 = fake_python(tmp_path / "py312" / "python3.12", "3.12")
    out = dry_install(venv_311, f"PYTHON={py312}")
    assert f"rebuilding {venv_311}: it runs Python 3.11, PYTHON={py312} is 3.12" in out
    assert f"rm -rf {venv_311}" in out and f"{py312} -m venv {venv_311}" in out


def test_install_is_a_no_op_when_nothing_changed(tmp_path, venv_311):
    py311 = fake_python(tmp_path / "py311" / "python3.11", "3.11")
    for args in ([], [f"PYTHON={py311}"]):  # a plain `make install` keeps the venv's Python
        out = dry_install(venv_311, *args)
        assert "Nothing to be done for 'install'" in out and "pip" not in out


def test_install_refuses_a_python_that_does_not_run(tmp_path, venv_311):
    """Run for real: the recipe's first line stops it, before the venv is touched."""
    nope = tmp_path / "nope"
    done = make_install(venv_311, f"PYTHON={nope}", dry=False)
    assert done.returncode != 0
    assert f"make: PYTHON={nope} does not run a Python" in done.stderr
    assert (venv_311 / "bin" / "python").exists()


def test_py_on_the_command_line_is_refused_before_the_venv_is_touched(tmp_path, venv_311):
    """PY is derived from VENV; a PY given by hand used to make the venv look like another
    Python's, and the install recipe removed it. Run for real: make stops, the venv stays."""
    for target in ("install", "test"):
        done = make_install(venv_311, f"PY={tmp_path / 'nope'}", dry=False, target=target)
        assert done.returncode != 0
        assert "cannot be set: it is $(VENV)/bin/python; give PYTHON=" in done.stderr
        assert (venv_311 / "bin" / "python").exists() and (venv_311 / ".installed").exists()


def test_install_cuda_adds_the_cuda_build_of_the_pinned_jax(tmp_path, venv_311):
    """jax[cuda12] under constraints.txt is the pinned jax's CUDA build (its extra pins the
    plugin to that version); CUDA=13 picks the other build; the venv itself is left as it is."""
    for args, extra in (((), "cuda12"), (("CUDA=13",), "cuda13")):
        done = make_install(venv_311, *args, target="install-cuda")
        out = done.stdout + done.stderr
        assert done.returncode == 0, out
        assert f"{venv_311}/bin/python -m pip install -c constraints.txt 'jax[{extra}]'" in out
        assert "jax.devices()" in out  # and it shows what JAX sees
        assert "rebuilding" not in out and "-m venv" not in out
    fresh = dry_install(tmp_path / "new")  # no venv yet: the whole default install
    assert "-e '.[dev]'" in fresh and "jax[cuda" not in fresh


def test_install_original_builds_its_own_venv_and_install_never_does(tmp_path):
    """The original MP-DQN's venv (torch, gym 0.26) is its own target and its own folder; the
    default install and the test suite never touch it (checked with `make -n`)."""
    orig = tmp_path / "orig"
    done = make_install(tmp_path / "venv", f"ORIG_VENV={orig}", target="install-original")
    out = done.stdout + done.stderr
    assert done.returncode == 0, out
    assert f"{orig}/bin/python -m pip install -r benchmarks/pamdp_original_requirements.txt" in out
    assert "-e '.[dev]'" not in out  # the project is not installed there
    requirements = (REPO / "benchmarks" / "pamdp_original_requirements.txt").read_text()
    assert "torch==" in requirements and "gym==0.26.2" in requirements
    for target in ("install", "test"):
        plain = dry_install(tmp_path / "new", f"ORIG_VENV={orig}") if target == "install" else ""
        plain += make_install(tmp_path / "new", f"ORIG_VENV={orig}", target=target).stdout
        assert str(orig) not in plain and "pamdp_original" not in plain and "torch" not in plain


def test_install_hybrid_builds_its_own_venv_and_install_never_does(tmp_path):
    """The venv of their agent on our env (the project under constraints.txt, torch, gym 0.26) is
    its own target and folder; the default install and the test suite never touch it."""
    hybrid = tmp_path / "hybrid"
    done = make_install(tmp_path / "venv", f"HYBRID_VENV={hybrid}", target="install-hybrid")
    out = done.stdout + done.stderr
    assert done.returncode == 0, out
    want = "-m pip install -c constraints.txt -e . -r benchmarks/pamdp_hybrid_requirements.txt"
    assert f"{hybrid}/bin/python {want}" in out
    requirements = (REPO / "benchmarks" / "pamdp_hybrid_requirements.txt").read_text()
    assert "torch==" in requirements and "gym==0.26.2" in requirements
    for target in ("install", "test"):
        plain = (
            dry_install(tmp_path / "new", f"HYBRID_VENV={hybrid}") if target == "install" else ""
        )
        plain += make_install(tmp_path / "new", f"HYBRID_VENV={hybrid}", target=target).stdout
        assert str(hybrid) not in plain and "pamdp_hybrid" not in plain and "torch" not in plain


def test_the_default_suite_adds_its_xla_level_to_the_users_flags_and_nothing_else_does(venv_311):
    """`make test` compiles at XLA:CPU's backend level 1 (the Makefile says why), appended to the
    caller's own XLA_FLAGS; TEST_XLA_FLAGS= runs it at XLA's default; test-slow never adds it."""
    level = "--xla_backend_optimization_level=1"
    suite = make_install(venv_311, target="test").stdout
    assert f'XLA_FLAGS="$XLA_FLAGS {level}"' in suite and "-m pytest -q -n 2" in suite
    assert level not in make_install(venv_311, "TEST_XLA_FLAGS=", target="test").stdout
    assert level not in make_install(venv_311, target="test-slow").stdout

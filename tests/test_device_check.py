"""benchmarks/device_check.sh and .py: the quick mode runs every step on a CPU; a full check on a
CPU stops before measuring; the report names the cases that did not finish."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPT = BENCHMARKS / "device_check.sh"
sys.path.insert(0, str(BENCHMARKS))  # as the script runs
import device_check  # noqa: E402

on_cpu = pytest.mark.skipif(jax.default_backend() != "cpu", reason="checks the CPU refusal")


def run_script(*args: str, **env: str) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if not k.startswith("DEVICE_CHECK_")}
    environ.update(PYTHON=sys.executable, **env)
    return subprocess.run(
        ["bash", str(SCRIPT), *args], env=environ, capture_output=True, text=True, timeout=600
    )


# ~20 s of CPU time (two Python starts, one -O0 compile of the smoke chunk): 40 s on a loaded
# 2-core machine, over the default suite's per-test budget
@pytest.mark.slow
def test_quick_check_runs_every_step_on_a_cpu(tmp_path):
    out = tmp_path / "check"
    done = run_script(str(out), "--quick")
    assert done.returncode == 0, done.stdout + done.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["devices"]["backend"] == jax.default_backend()
    [case] = results["cases"]
    assert case["status"] == "ok" and case["seeds"] == 2 and case["preset"] == "smoke"
    assert case["seed_axis_setting"] == "auto" and case["seed_axis"] == "map"  # auto on a CPU
    assert case["episodes_per_s"] > 0 and case["compile_s"] > 0 and case["losses_finite"]
    assert case["state_bytes"] > 0 and len(case["chunk_s"]) == device_check.REPEATS[True]
    assert "| 2 | map (auto) |" in (out / "results.md").read_text()
    assert (out / "case-2.rc").read_text().strip() == "0"
    assert (out / "nvidia-smi.txt").exists() and (out / "devices.log").exists()


@on_cpu
def test_a_full_check_on_a_cpu_stops_before_measuring(tmp_path):
    """JAX falls back to the CPU when its CUDA plugin is missing: a full check says so and
    measures nothing (a CPU would only run into the timeouts)."""
    out = tmp_path / "check"
    done = run_script(str(out), DEVICE_CHECK_CASES="1")  # one case, if it did not stop
    assert done.returncode == device_check.NOT_A_GPU, done.stdout + done.stderr
    printed = done.stdout + done.stderr  # the steps' output goes through tee to stdout
    assert "JAX sees no accelerator" in printed and "make install-cuda" in printed
    assert json.loads((out / "devices.json").read_text())["backend"] == "cpu"
    assert not list(out.glob("case-*")) and not (out / "results.md").exists()


def test_an_unknown_option_is_one_line(tmp_path):
    done = run_script(str(tmp_path), "--fast")
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "unknown option --fast" in done.stderr


def test_the_report_names_the_cases_that_did_not_finish(tmp_path, capsys):
    ok = {"case": "1", "status": "ok", "seeds": 1, "seed_axis_setting": "auto"}
    ok.update(seed_axis="vmap", episodes_per_s=12.5, episodes_per_s_per_seed=12.5)
    ok.update(chunk_s=[1.6, 1.5, 1.7], first_chunk_s=2.0, lower_s=3.0, compile_s=40.0)
    ok.update(peak_bytes=3 * 2**30, state_bytes=2**27, losses_finite=True)
    (tmp_path / "case-1.json").write_text(json.dumps(ok))
    for name, rc in (("case-20", "124"), ("case-50", "skipped"), ("case-5-map", "1")):
        (tmp_path / f"{name}.rc").write_text(rc + "\n")
    assert device_check.report(tmp_path, ["1", "20", "50", "5:map"]) == 1  # not all finished
    table = (tmp_path / "results.md").read_text()
    assert "| 1 | vmap (auto) | 12.50 | 12.50 | 1.600 | 2.00 | 3.0 | 40.0 | 3,072 MiB |" in table
    assert "| 20 | timed out |" in table and "| 50 | skipped (budget) |" in table
    assert "| 5:map | failed (exit 1) |" in table
    statuses = [c["status"] for c in json.loads((tmp_path / "results.json").read_text())["cases"]]
    assert statuses == ["ok", "timed out", "skipped (budget)", "failed (exit 1)"]


@pytest.mark.parametrize("case", ["0", "5:pmap", "five"])
def test_a_bad_case_is_refused(case):
    with pytest.raises(SystemExit, match="bad case"):
        device_check.parse_case(case)

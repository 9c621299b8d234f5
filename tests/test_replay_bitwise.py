"""Training numbers are bitwise those recorded before the replay kept each observation once
(tests/bitwise_cases.py; tests/fixtures/replay_bitwise.json, recorded at commit 55c6185): every
metric, the agent states (params, targets, optimiser states), the run keys and the stored
transitions, for every learning algorithm, both update schedules and float64 observations under
x64, with the frame ring sized for any episodes (replay_min_run 1) and for the cases' runs.

Bits are a promise of one kind of machine (tests/pins.py): the metrics are compared everywhere
within the pins' tolerance; the digests of the states, keys and stored transitions only on the
machine the fixture names ("machine": instruction set and jaxlib, where they were recorded and
checked), and elsewhere the test says so when it skips them."""

import json
from pathlib import Path

import numpy as np
import pytest
from bitwise_cases import CASES, train
from pins import assert_close_to_recorded, machine

RECORDED = json.loads((Path(__file__).parent / "fixtures" / "replay_bitwise.json").read_text())
MACHINE = RECORDED.pop("machine")
# (case, replay_min_run): each case once, at the largest min_run its runs (consecutive stored
# steps) are sure to fit where that is more than 1 (spread's 25-step episodes, the two-step
# probe); terminations and rallies make the others' runs as short as one step. Every case passed
# at min_run 1 too when recorded.
RUNS = [(name, {"spread-pdgn": 25, "probe2-pdgn-r-x64": 2}.get(name, 1)) for name in CASES]


def check(name: str, min_run: int) -> None:
    got, want = train(name, replay_min_run=min_run), RECORDED[name]
    assert not got["overflowed"]
    assert got["size"] == want["size"]
    assert got["metrics"].keys() == want["metrics"].keys()
    for key, values in want["metrics"].items():
        got_values = np.asarray(got["metrics"][key], np.float32)
        assert_close_to_recorded(got_values, np.asarray(values, np.float32), key, f"{name}: ")
    here = machine()
    if here != MACHINE:
        pytest.skip(f"metrics within tolerance; the digests hold on {MACHINE}, this is {here}")
    for key, values in want["metrics"].items():
        np.testing.assert_array_equal(
            np.asarray(got["metrics"][key], np.float32),
            np.asarray(values, np.float32),
            err_msg=f"{name}: {key}",
        )
    for part in ("agent", "key", "stored"):
        assert got[part] == want[part], f"{name}: {part} differs"


# a whole-program compile each (10-40 s of CPU): slow suite
@pytest.mark.slow
@pytest.mark.parametrize("name, min_run", RUNS)
def test_training_gives_the_recorded_bits(name, min_run):
    check(name, min_run)

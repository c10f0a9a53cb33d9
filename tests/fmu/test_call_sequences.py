"""Random FMI call sequences with arbitrary arguments (fmi_sequences.py), in a subprocess: a crash of the FMU
is a failure of this test, not of the test run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = Path(__file__).resolve().parent / "fmi_sequences.py"
EXAMPLES, STEPS = 150, 60  # 12-17 s; each sequence starts with a running instance of each interface

# outcomes every run reaches many times (hundreds per run when measured): if one is missing, the sequences
# stopped reaching the states they are meant to explore
EXPECTED_OUTCOMES = [
    "fmi2DoStep ok",
    "fmi2DoStep error",
    "fmi2DoStep discard",
    "fmi2SetFMUstate ok",
    "fmi2SetFMUstate error",
    "fmi2DeSerializeFMUstate ok",
    "fmi2DeSerializeFMUstate error",
    "fmi2SetContinuousStates ok",
    "fmi2CompletedIntegratorStep ok",
    "fmi2SetReal ok",
    "fmi2SetReal error",
    "fmi2GetReal ok",
    "fmi2GetReal error",
]


@pytest.mark.slow
def test_random_call_sequences_follow_the_state_machine_and_never_crash(plant_fmu):
    result = subprocess.run(
        [sys.executable, str(SCRIPT), str(plant_fmu), str(EXAMPLES), str(STEPS)],
        cwd=REPO,  # failing examples are kept in REPO/.hypothesis and replayed first on the next run
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        capture_output=True,
        text=True,
        timeout=900,
    )
    output = (result.stdout + result.stderr)[-20000:]
    if result.returncode < 0:
        pytest.fail(f"the FMU crashed the process ({signal.Signals(-result.returncode).name}):\n{output}")
    assert result.returncode == 0, f"a call sequence failed (shortest example below):\n{output}"
    outcomes = json.loads(result.stdout.splitlines()[-1])["outcomes"]
    missing = [o for o in EXPECTED_OUTCOMES if outcomes.get(o, 0) == 0]
    assert not missing, f"the sequences never reached {missing}; outcomes: {outcomes}"

"""Start-up stays light: the command line imports no heavy library that the command does not use.

`import cma` alone takes seconds (scipy.stats, matplotlib), SALib loads pandas, distributed its scheduler,
pydantic (the files' typed models, pipeline.study.schema) about 0.2 s: a command that needs none of them
must not pay for them, and `make pipeline` starts 17 step commands.
Each check runs in a fresh interpreter, since this process has imported everything already.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("cma", "SALib", "distributed", "matplotlib", "pydantic")

PROBE = """
import json, runpy, sys
sys.argv = ["pipeline", *json.loads(sys.argv[1])]
status = 0
try:
    runpy.run_module("pipeline", run_name="__main__")
except SystemExit as exc:
    status = exc.code
print(json.dumps([status, sorted(m for m in {heavy} if m in sys.modules)]), file=sys.stderr)
"""


@pytest.mark.parametrize("argv", [["--help"], ["simulate", "--help"], ["network", "--help"]])
def test_the_command_line_imports_no_heavy_library(argv):
    done = subprocess.run(
        [sys.executable, "-c", PROBE.format(heavy=HEAVY), json.dumps(argv)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(done.stderr.strip().splitlines()[-1]) == [0, []]


def test_the_probe_sees_a_heavy_import():
    """The check can fail: a command that does import one of them is seen."""
    done = subprocess.run(
        [sys.executable, "-c", "import cma\n" + PROBE.format(heavy=HEAVY), json.dumps(["--help"])],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "cma" in json.loads(done.stderr.strip().splitlines()[-1])[1]

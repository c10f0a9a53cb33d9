"""A short synthetic run folder for the animation tests."""

from __future__ import annotations

import pytest

from tests.animate.synthetic import write_trajectory


@pytest.fixture()
def run_dir(tmp_path):
    return write_trajectory(tmp_path / "run")

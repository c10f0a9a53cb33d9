"""Fixtures of the FMU tests."""

from __future__ import annotations

import pytest

from fmu.runtime import LoadedFmu


@pytest.fixture(scope="module")
def plant(plant_fmu):
    """The plant FMU, extracted once per test module."""
    with LoadedFmu(plant_fmu) as fmu:
        yield fmu

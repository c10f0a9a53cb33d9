"""Peterka's protocol: its settings, and a short run on the study's design through the driven plant."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import analysis.protocol as protocol_module
from analysis.frf.bands import peterka_bands
from analysis.protocol import run_protocol, stimulus_of
from analysis.stimulus import PRTS_REGISTERS
from pipeline.cosim.master import ClosedLoop
from pipeline.study.experiment import load_experiment
from pipeline.study.protocol import PRTS_STATES, Condition, Protocol


def test_protocol_defaults_are_peterkas():
    p = Protocol()
    assert (p.states, p.amplitudes_deg, p.cycles) == (242, (0.5, 1.0, 2.0, 4.0, 8.0), 6)
    labels = [c.label for c in p.conditions()]
    assert labels == [f"prts242_{a:g}deg" for a in p.amplitudes_deg] + ["prts80_0.5deg", "prts80_1deg"]
    # the human conditions are not run twice when the amplitude series is already 80-state
    assert len(Protocol(states=80, amplitudes_deg=(1.0, 4.0)).conditions()) == 3
    assert stimulus_of(Condition(242, 2.0, 6)).peak_to_peak == pytest.approx(np.radians(2.0))
    assert set(PRTS_STATES) == set(PRTS_REGISTERS)  # the lengths the settings allow are those generated


@pytest.mark.parametrize(
    "settings, match",
    [
        ({"cycles": 1}, "cycles must be an integer >= 2"),
        ({"human_cycles": True}, "human_cycles must be an integer >= 2"),
        ({"amplitudes_deg": (1.0, 1.0)}, "distinct"),
        ({"amplitudes_deg": (0.0,)}, r"\(0, 16\]"),
        ({"amplitudes_deg": ()}, "at least one amplitude"),
        ({"amplitudes_deg": (float("nan"),)}, "distinct peak-to-peak amplitudes"),
        ({"amplitudes_deg": ("1",)}, "numbers"),
        ({"states": 81}, "states must be one of"),
        ({"speed": 2}, "unknown protocol setting"),
    ],
)
def test_bad_settings_are_refused(settings, match):
    with pytest.raises(ValueError, match=match):
        Protocol.from_settings(settings)


def test_a_short_protocol_on_the_study_design(driven_plant_fmu):
    # under the first reconstruction, whose dead band docs/analysis.md measures (motor neurons idling at rest)
    x = dataclasses.replace(load_experiment("fsa"), reading="reconstruction_v1")
    with ClosedLoop(driven_plant_fmu, x) as loop:
        free = loop.network.spec.free_parameter_defaults()
    result = run_protocol(
        driven_plant_fmu,
        x,
        free,
        Protocol.from_settings(
            {"states": 80, "amplitudes_deg": [1.0], "cycles": 3, "human_amplitudes_deg": []}
        ),
    )
    (c,) = result.conditions
    assert c.failure is None and c.frf.n_averages == 2
    np.testing.assert_allclose(
        c.frf.freq_hz, [np.mean(b) / 20.0 for b in peterka_bands(stimulus_of(c.condition))]
    )
    assert c.linear.freq_hz.shape == c.frf.freq_hz.shape
    assert 0.1 < c.max_ankle_deg < 7.0  # it sways and stays off the stop
    assert c.orbit["samples"] > 100
    # the quiet-stance run: the study's design rests in a dead band off upright (docs/analysis.md)
    quiet = result.quiet_stance
    assert quiet["duration_s"] == pytest.approx(60.0)
    assert 0.1 < abs(quiet["mean_lean_deg"]) < 1.0 and quiet["peak_to_peak_deg"] < 1.0
    assert result.wall_time_s > 0


def test_the_batches_cover_every_condition_once_and_the_quiet_stance_with_the_first_length():
    protocol = Protocol()  # five 242-state conditions and two 80-state ones
    for size in (1, 2, 3, 8):
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(protocol_module, "BATCH_RUNS", size)
            batches = protocol_module._batches(protocol)
        runs = [c for b in batches for c in b.conditions]
        assert sorted(runs, key=str) == sorted(protocol.conditions(), key=str)
        assert all(len(b.conditions) + b.quiet_stance <= size for b in batches)
        (quiet,) = [b for b in batches if b.quiet_stance]
        assert quiet.period_s == stimulus_of(Condition(242, 1.0, 6)).period_s
        for b in batches:
            assert {stimulus_of(c).period_s for c in b.conditions} <= {b.period_s}


def test_the_results_do_not_depend_on_how_the_runs_are_batched(driven_plant_fmu):
    # the runs are independent: one per batch (the default, for memory) and all together give the same
    # numbers, bit for bit
    x = dataclasses.replace(load_experiment("fsa"), reading="reconstruction_v1")
    with ClosedLoop(driven_plant_fmu, x) as loop:
        free = loop.network.spec.free_parameter_defaults()
    protocol = Protocol.from_settings(
        {"states": 80, "amplitudes_deg": [1.0, 4.0], "cycles": 2, "human_amplitudes_deg": []}
    )
    results = []
    for size in (1, 3):
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(protocol_module, "BATCH_RUNS", size)
            results.append(run_protocol(driven_plant_fmu, x, free, protocol))
    alone, together = results
    assert alone.quiet_stance == together.quiet_stance
    for a, b in zip(alone.conditions, together.conditions, strict=True):
        assert a.condition == b.condition and a.failure is None and b.failure is None
        for curve in ("frf", "linear"):
            np.testing.assert_array_equal(getattr(a, curve).response, getattr(b, curve).response)
        assert (a.orbit, a.max_ankle_deg, a.rms_sway_deg) == (b.orbit, b.max_ankle_deg, b.rms_sway_deg)

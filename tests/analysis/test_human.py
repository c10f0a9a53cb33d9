"""The shipped human reference FRFs and the band-by-band comparison with them."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.frequency import FRFCurve
from analysis.human import HUMAN_FRF_CSV, compare_with_human, load_human_frfs, matching_condition


def test_the_table_holds_the_four_conditions_of_the_source():
    conditions = load_human_frfs()
    assert sorted(conditions) == ["ec_hip_0p5deg", "ec_hip_1deg", "ec_shoulder_1deg", "eo_hip_1deg"]
    c = conditions["ec_hip_0p5deg"]
    assert (c.eyes, c.segment, c.amplitude_deg) == ("closed", "hip", 0.5)
    np.testing.assert_allclose(c.freq_hz, [0.05, 0.15, 0.3, 0.4, 0.55, 0.7, 0.9, 1.1, 1.35, 1.75, 2.2])
    # spot values of the CSV (shared/data README: gain about 1-2 at 0.05 Hz, a peak at 0.3-0.7 Hz)
    assert (c.gain_mean[0], c.gain_sd[0], c.phase_mean_deg[0], c.phase_sd_deg[0]) == (2.13, 0.61, 25.6, 18.5)
    assert int(np.argmax(c.gain_mean)) == 2
    # gain lower at 1 deg than at 0.5 deg at the low frequencies (sensory reweighting)
    assert np.all(conditions["ec_hip_1deg"].gain_mean[:4] < c.gain_mean[:4])
    assert matching_condition(conditions, 1.0).key == "ec_hip_1deg"
    assert matching_condition(conditions, 2.0) is None
    assert (HUMAN_FRF_CSV.parent / "README.md").is_file()  # the provenance travels with the data


def test_inside_and_outside_the_band():
    human = load_human_frfs()["ec_hip_1deg"]
    mean = human.gain_mean * np.exp(1j * np.radians(human.phase_mean_deg))
    inside = compare_with_human(FRFCurve.from_arrays("mean", human.freq_hz, mean), human)
    assert inside["both_inside"] == inside["n_bands"] == 11
    # one turn of phase away is the same response
    turned = compare_with_human(
        FRFCurve.from_arrays("turned", human.freq_hz, mean * np.exp(2j * np.pi)), human
    )
    assert turned["phase_inside"] == 11
    # three SD above the mean gain is outside; 10 deg beyond 2 SD of phase is outside
    high = (human.gain_mean + 3 * human.gain_sd) * np.exp(1j * np.radians(human.phase_mean_deg))
    assert compare_with_human(FRFCurve.from_arrays("high", human.freq_hz, high), human)["gain_inside"] == 0
    late = human.gain_mean * np.exp(1j * np.radians(human.phase_mean_deg - 2 * human.phase_sd_deg - 10))
    result = compare_with_human(FRFCurve.from_arrays("late", human.freq_hz, late), human)
    outside = [b for b in result["bands"] if not b["phase_inside"]]
    assert len(outside) == sum(2 * human.phase_sd_deg + 10 < 180)  # wrapped: beyond 180 deg it comes back
    with pytest.raises(ValueError, match="not on the human data's frequencies"):
        compare_with_human(FRFCurve.from_arrays("other", human.freq_hz * 1.1, mean), human)


def test_a_malformed_table_is_refused(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("freq_hz,ec_hip_1deg_gain_mean\n0.05,1.0\n")
    with pytest.raises(ValueError, match="lacks"):
        load_human_frfs(bad)
    bad.write_text("freq_hz,something\n0.05,1.0\n")
    with pytest.raises(ValueError, match="unrecognized column 'something'"):
        load_human_frfs(bad)

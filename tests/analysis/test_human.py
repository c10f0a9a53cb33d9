"""The shipped human reference FRFs and the band-by-band comparison with them."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.frf.curve import FRFCurve
from analysis.human import HUMAN_FRF_CSV, band_at, compare_with_human, load_human_frfs, matching_condition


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
    # three SD of log gain above or below the mean is outside, 1.5 SD inside the 2 SD band but not the 1 SD
    for z, inside_2sd, inside_1sd in ((3.0, 0, 0), (-3.0, 0, 0), (1.5, 11, 0), (-0.9, 11, 11)):
        gain = human.gain_mean * np.exp(z * human.gain_sd / human.gain_mean)
        shifted = compare_with_human(
            FRFCurve.from_arrays(
                "shifted", human.freq_hz, gain * np.exp(1j * np.radians(human.phase_mean_deg))
            ),
            human,
        )
        assert shifted["gain_inside"] == inside_2sd and shifted["both_inside_1sd"] == inside_1sd
        assert [b["gain_z"] for b in shifted["bands"]] == pytest.approx([z] * 11)
        assert shifted["rms_log_gain_db"] == pytest.approx(
            np.sqrt(np.mean(np.square(20 / np.log(10) * z * human.gain_sd / human.gain_mean)))
        )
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


def test_a_phase_band_that_covers_the_circle_is_flagged_vacuous():
    human = load_human_frfs()["ec_hip_0p5deg"]
    mean = human.gain_mean * np.exp(1j * np.radians(human.phase_mean_deg))
    result = compare_with_human(FRFCurve.from_arrays("mean", human.freq_hz, mean), human)
    assert result["vacuous_phase_bands_hz"] == [
        float(f) for f, sd in zip(human.freq_hz, human.phase_sd_deg, strict=True) if sd >= 90
    ]
    assert result["vacuous_phase_bands_hz"]  # the 0.5 deg condition has such bands at 1.35-2.2 Hz


def test_the_band_between_the_tables_frequencies_is_interpolated_in_log_frequency():
    human = load_human_frfs()["ec_hip_1deg"]
    at_table = band_at(human, 0.15)
    assert at_table["gain_mean"] == pytest.approx(2.65) and at_table["phase_sd_deg"] == pytest.approx(19.9)
    middle = band_at(human, float(np.sqrt(0.30 * 0.40)))  # halfway in log frequency
    assert middle["gain_mean"] == pytest.approx(np.sqrt(2.65 * 2.72))
    assert middle["phase_mean_deg"] == pytest.approx((-32.1 - 59.1) / 2)
    with pytest.raises(ValueError, match="outside the human data"):
        band_at(human, 0.01)


def _card(gain: float, lag_deg: float, freq_hz: float = 0.15, amplitude_deg: float = 1.0) -> dict:
    platform = {"angular_frequency_rad_s": 2 * np.pi * freq_hz, "amplitude_deg": amplitude_deg}
    return {
        "experiment": {"platform": platform},
        "runs": {"study_pso": {"body_gain": gain, "phase_lag_deg": lag_deg}},
    }


def test_the_human_like_row_judges_the_study_pso_body_against_peoples_band_at_its_frequency():
    from analysis.report_replication import human_like_row

    # at 0.15 Hz, eyes closed, 1 deg p-p: gain 2.65 +- 0.65, phase -2.6 +- 19.9 deg
    mean = human_like_row(_card(2.65, 2.6))
    assert mean["passed"] and mean["numbers"]["gain_z"] == pytest.approx(0, abs=1e-12)
    assert mean["numbers"]["phase_z"] == pytest.approx(0, abs=1e-12)
    # the study's PSO values as measured on the default reading: gain 1.28, lag 11.2 deg: too stiff
    stiff = human_like_row(_card(1.28, 11.2))
    assert not stiff["passed"]
    assert stiff["numbers"]["gain_z"] == pytest.approx(np.log(1.28 / 2.65) / (0.65 / 2.65))
    late = human_like_row(_card(2.65, 2.6 + 2.01 * 19.9))  # 2.01 SD later than people
    assert not late["passed"] and late["numbers"]["phase_z"] == pytest.approx(-2.01)
    assert "2 deg p-p" in stiff["metric"]  # the amplitude caveat is stated


def test_the_digitized_peterka_2002_curve_is_the_shared_files_and_a_copy_of_it_compares_as_equal():
    from analysis.human import compare_with_digitized, digitized_curve, load_peterka2002_curve

    d = load_peterka2002_curve()
    # spot values of the file (its first and last rows) and its 2 deg p-p condition
    assert (d.gain_freq_hz[0], d.gain[0], d.phase_freq_hz[-1], d.phase_deg[-1]) == (
        0.0143,
        0.536,
        2.214,
        -300.0,
    )
    assert d.amplitude_deg == 2.0 and len(d.gain) == len(d.phase_deg) == len(d.coherence) == 15
    # a response through every digitized point, on a dense grid: ratio 1 and no phase difference; its gain
    # doubled is 6.02 dB off; a turn of phase is the same response
    f = np.unique(np.concatenate([np.geomspace(0.01, 3.0, 400), d.gain_freq_hz, d.phase_freq_hz]))
    gain = np.exp(np.interp(np.log(f), np.log(d.gain_freq_hz), np.log(d.gain)))
    phase = np.interp(np.log(f), np.log(d.phase_freq_hz), d.phase_deg)
    same = compare_with_digitized(FRFCurve.from_arrays("same", f, gain * np.exp(1j * np.radians(phase))), d)
    assert same["rms_log_gain_db"] < 1e-9 and same["rms_phase_deg"] < 1e-9
    assert same["points_outside_span"] == 0 and len(same["gain"]) == len(same["phase"]) == 15
    doubled = FRFCurve.from_arrays("doubled", f, 2 * gain * np.exp(1j * np.radians(phase + 360.0)))
    off = compare_with_digitized(doubled, d)
    assert off["rms_log_gain_db"] == pytest.approx(20 * np.log10(2)) and off["rms_phase_deg"] < 1e-9
    # a response that spans less leaves the points outside it out, and says how many
    narrow = FRFCurve.from_arrays(
        "narrow", f[(f > 0.05) & (f < 2.0)], np.ones(((f > 0.05) & (f < 2.0)).sum())
    )
    assert compare_with_digitized(narrow, d)["points_outside_span"] == 6
    # the figure's curve passes through the digitized gains
    np.testing.assert_allclose(digitized_curve("d", d).gain, d.gain)

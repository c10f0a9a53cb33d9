"""Human reference FRFs (analysis/data, with its provenance) and the band-by-band comparison with them.

The data are the group mean and SD of 49 normal subjects' body-sway FRFs to an 80-state PRTS tilt
(analysis/data/README.md). A model or SNS response "falls inside" a band when its log gain lies within
N SD of the log of the mean gain and its phase, put on the 360° branch nearest the mean (the circular
difference), within N SD of the mean phase, for N = 2 (the band) and N = 1. Gains are ratios, so their
spread is judged on the log scale: the source gives the linear mean and SD, and the SD of the log gain is
taken as SD/mean (the delta method), which keeps the band's lower edge above 0 where mean - 2 SD is not.
A phase test whose band covers the whole circle (N·SD ≥ 180°) passes any phase: such bands are flagged as
vacuous.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.frf.curve import FRFCurve

DATA_DIR = Path(__file__).resolve().parent / "data"
HUMAN_FRF_CSV = DATA_DIR / "human_tilt_frf_comtest.csv"
SOURCE = (
    "49 normal subjects, 80-state PRTS tilt (Freiburg posture lab, VittorioFreiburg/COMTEST commit 64875c85,"
    " 'NP Gain und Phase.xls'; group mean and SD recomputed); analysis/data/README.md"
)
#: how many standard deviations make the band
N_SD = 2.0
_COLUMN = re.compile(r"^(ec|eo)_(hip|shoulder)_(\w+?)deg_(gain|phase_deg)_(mean|sd)$")


@dataclass(frozen=True)
class HumanCondition:
    """Group mean and SD of one condition (eyes, segment, tilt amplitude peak to peak) at 11 frequencies."""

    key: str
    eyes: str  # "closed" or "open"
    segment: str  # "hip" or "shoulder"
    amplitude_deg: float
    freq_hz: np.ndarray
    gain_mean: np.ndarray
    gain_sd: np.ndarray
    phase_mean_deg: np.ndarray
    phase_sd_deg: np.ndarray

    @property
    def label(self) -> str:
        return f"human, eyes {self.eyes}, {self.segment}, {self.amplitude_deg:g} deg p-p (mean ± {N_SD:g} SD)"

    @property
    def log_gain_sd(self) -> np.ndarray:
        """SD of the natural log of the gain, from the linear mean and SD (delta method)."""
        return self.gain_sd / self.gain_mean

    @property
    def gain_band(self) -> tuple[np.ndarray, np.ndarray]:
        spread = np.exp(N_SD * self.log_gain_sd)
        return self.gain_mean / spread, self.gain_mean * spread

    @property
    def phase_band_deg(self) -> tuple[np.ndarray, np.ndarray]:
        return self.phase_mean_deg - N_SD * self.phase_sd_deg, self.phase_mean_deg + N_SD * self.phase_sd_deg


def load_human_frfs(path: Path = HUMAN_FRF_CSV) -> dict[str, HumanCondition]:
    """Every condition of the human FRF table, by key (e.g. ``"ec_hip_0p5deg"``)."""
    path = Path(path)
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows or "freq_hz" not in rows[0]:
        raise ValueError(f"{path}: expected a CSV with a freq_hz column and condition columns")
    columns = {name: np.array([float(r[name]) for r in rows]) for name in rows[0]}
    parts: dict[str, dict] = {}
    for name in columns:
        if name == "freq_hz":
            continue
        match = _COLUMN.match(name)
        if not match:
            raise ValueError(f"{path}: unrecognized column {name!r}")
        eyes, segment, amplitude, quantity, statistic = match.groups()
        key = f"{eyes}_{segment}_{amplitude}deg"
        entry = parts.setdefault(
            key,
            {
                "eyes": "closed" if eyes == "ec" else "open",
                "segment": segment,
                "amplitude_deg": float(amplitude.replace("p", ".")),
            },
        )
        entry[f"{'gain' if quantity == 'gain' else 'phase'}_{statistic}"] = columns[name]
    conditions = {}
    for key, e in parts.items():
        missing = {"gain_mean", "gain_sd", "phase_mean", "phase_sd"} - set(e)
        if missing:
            raise ValueError(f"{path}: condition {key} lacks {sorted(missing)}")
        conditions[key] = HumanCondition(
            key,
            e["eyes"],
            e["segment"],
            e["amplitude_deg"],
            columns["freq_hz"],
            e["gain_mean"],
            e["gain_sd"],
            e["phase_mean"],
            e["phase_sd"],
        )
    return conditions


def matching_condition(conditions: dict[str, HumanCondition], amplitude_deg: float) -> HumanCondition | None:
    """The eyes-closed hip condition at ``amplitude_deg`` (the closest to a proprioceptive body sway)."""
    for c in conditions.values():
        if c.eyes == "closed" and c.segment == "hip" and math.isclose(c.amplitude_deg, amplitude_deg):
            return c
    return None


def z_scores(response, gain_mean, log_gain_sd, phase_mean_deg, phase_sd_deg):
    """(log-gain z, phase z, phase on the branch nearest the mean) of complex responses against human
    statistics: the phase difference is the wrapped (circular) one."""
    response = np.asarray(response, complex)
    phase = phase_mean_deg + np.degrees(np.angle(response * np.exp(-1j * np.radians(phase_mean_deg))))
    return np.log(np.abs(response) / gain_mean) / log_gain_sd, (phase - phase_mean_deg) / phase_sd_deg, phase


def compare_with_human(curve: FRFCurve, human: HumanCondition) -> dict:
    """Band by band: does ``curve`` (on the human frequencies) fall inside the human band (module docstring),
    at ±2 SD and at ±1 SD, and how far from the human mean is it (RMS in dB and degrees)?"""
    if curve.freq_hz.shape != human.freq_hz.shape or not np.allclose(curve.freq_hz, human.freq_hz, rtol=1e-9):
        raise ValueError(
            f"curve {curve.label!r} is not on the human data's frequencies {human.freq_hz.tolist()} Hz;"
            " estimate it from the 80-state PRTS with Peterka's bands"
        )
    gain_lo, gain_hi = human.gain_band
    phase_lo, phase_hi = human.phase_band_deg
    gain_z, phase_z, phase = z_scores(
        curve.response, human.gain_mean, human.log_gain_sd, human.phase_mean_deg, human.phase_sd_deg
    )
    bands = []
    for k, f in enumerate(curve.freq_hz):
        bands.append(
            {
                "freq_hz": float(f),
                "gain": float(curve.gain[k]),
                "gain_band": [float(gain_lo[k]), float(gain_hi[k])],
                "gain_z": float(gain_z[k]),
                "gain_inside": bool(abs(gain_z[k]) <= N_SD),
                "phase_deg": float(phase[k]),
                "phase_band_deg": [float(phase_lo[k]), float(phase_hi[k])],
                "phase_z": float(phase_z[k]),
                "phase_inside": bool(abs(phase_z[k]) <= N_SD),
                "inside_1sd": bool(abs(gain_z[k]) <= 1.0 and abs(phase_z[k]) <= 1.0),
                "phase_test_vacuous": bool(N_SD * human.phase_sd_deg[k] >= 180.0),
                "coherence": None if curve.coherence is None else float(curve.coherence[k]),
            }
        )
    return {
        "human": human.key,
        "label": human.label,
        "bands": bands,
        "gain_inside": sum(b["gain_inside"] for b in bands),
        "phase_inside": sum(b["phase_inside"] for b in bands),
        "both_inside": sum(b["gain_inside"] and b["phase_inside"] for b in bands),
        "both_inside_1sd": sum(b["inside_1sd"] for b in bands),
        "vacuous_phase_bands_hz": [b["freq_hz"] for b in bands if b["phase_test_vacuous"]],
        "rms_log_gain_db": float(np.sqrt(np.mean(np.square(20 * np.log10(curve.gain / human.gain_mean))))),
        "rms_phase_deg": float(np.sqrt(np.mean(np.square(phase - human.phase_mean_deg)))),
        "n_bands": len(bands),
    }


def band_at(human: HumanCondition, freq_hz: float) -> dict:
    """The human mean and SD at one frequency between the table's: log gain and phase interpolated
    linearly in log frequency (the table's bands are about evenly spaced there)."""
    f = np.log(human.freq_hz)
    if not human.freq_hz[0] <= freq_hz <= human.freq_hz[-1]:
        raise ValueError(
            f"{freq_hz:g} Hz lies outside the human data's {human.freq_hz[0]:g}-{human.freq_hz[-1]:g} Hz"
        )
    x = math.log(freq_hz)
    return {
        "freq_hz": freq_hz,
        "gain_mean": float(np.exp(np.interp(x, f, np.log(human.gain_mean)))),
        "log_gain_sd": float(np.interp(x, f, human.log_gain_sd)),
        "phase_mean_deg": float(np.interp(x, f, human.phase_mean_deg)),
        "phase_sd_deg": float(np.interp(x, f, human.phase_sd_deg)),
    }


#: a second-hand digitization of Peterka 2002's Fig. 5C (analysis/data/README.md): illustration only
PETERKA_2002_CSV = DATA_DIR / "peterka2002_fig5c_digitized.csv"
PETERKA_2002_SOURCE = (
    "Peterka (2002) Fig. 5C, 2 deg p-p 242-state PRTS, eyes closed, as digitized second-hand in the public"
    " repository Otis-Spunkmeyer/Vestibular-System-Thesis (panel and condition unverified, values snapped"
    " to grid lines: about +-10 % gain, +-5 deg phase); analysis/data/README.md"
)


@dataclass(frozen=True)
class DigitizedCurve:
    """A Bode plot read off a figure: gain, phase and coherence, each at its own frequencies."""

    amplitude_deg: float
    gain_freq_hz: np.ndarray
    gain: np.ndarray
    phase_freq_hz: np.ndarray
    phase_deg: np.ndarray
    coherence_freq_hz: np.ndarray
    coherence: np.ndarray


def load_peterka2002_curve(path: Path = PETERKA_2002_CSV) -> DigitizedCurve:
    """The digitized Peterka 2002 curve (2 deg p-p); its first line is a comment."""
    path = Path(path)
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    names = ("gain_freq_hz", "gain", "phase_freq_hz", "phase_deg", "coherence_freq_hz", "coherence")
    if not rows or set(rows[0]) != set(names):
        raise ValueError(f"{path}: expected the columns {', '.join(names)}")
    columns = [np.array([float(r[n]) for r in rows]) for n in names]
    return DigitizedCurve(2.0, *columns)


def compare_with_digitized(curve: FRFCurve, digitized: DigitizedCurve) -> dict:
    """Our FRF at the digitized points inside its frequency span, gain and unwrapped phase interpolated
    linearly in log frequency: the gain ratio (ours / digitized) and the phase difference on the nearest
    360 deg branch at each point, and their RMS (dB, degrees). A picture of likeness, not a test."""
    log_f = np.log(curve.freq_hz)
    lo, hi = curve.freq_hz[0], curve.freq_hz[-1]

    def inside(f):
        return (f >= lo) & (f <= hi)

    g = inside(digitized.gain_freq_hz)
    ours_gain = np.exp(np.interp(np.log(digitized.gain_freq_hz[g]), log_f, np.log(curve.gain)))
    p = inside(digitized.phase_freq_hz)
    ours_phase = np.interp(np.log(digitized.phase_freq_hz[p]), log_f, curve.phase_deg)
    difference = (ours_phase - digitized.phase_deg[p] + 180.0) % 360.0 - 180.0
    ratio_db = 20.0 * np.log10(ours_gain / digitized.gain[g])
    return {
        "source": PETERKA_2002_SOURCE,
        "amplitude_deg": digitized.amplitude_deg,
        "gain": [
            {"freq_hz": float(f), "digitized": float(d), "ours": float(o), "ratio": float(o / d)}
            for f, d, o in zip(digitized.gain_freq_hz[g], digitized.gain[g], ours_gain, strict=True)
        ],
        "phase": [
            {"freq_hz": float(f), "digitized_deg": float(d), "ours_deg": float(o), "difference_deg": float(e)}
            for f, d, o, e in zip(
                digitized.phase_freq_hz[p], digitized.phase_deg[p], ours_phase, difference, strict=True
            )
        ],
        "rms_log_gain_db": float(np.sqrt(np.mean(ratio_db**2))),
        "rms_phase_deg": float(np.sqrt(np.mean(difference**2))),
        "points_outside_span": int((~g).sum() + (~p).sum()),
    }


def digitized_curve(label: str, digitized: DigitizedCurve) -> FRFCurve:
    """The digitized curve as an FRFCurve at its gain points, for a Bode figure: its phase interpolated
    onto them linearly in log frequency (held at the ends)."""
    phase = np.interp(np.log(digitized.gain_freq_hz), np.log(digitized.phase_freq_hz), digitized.phase_deg)
    return FRFCurve.from_arrays(
        label, digitized.gain_freq_hz, digitized.gain * np.exp(1j * np.radians(phase))
    )

"""Peterka's frequency bands of a PRTS: which odd harmonics of the cycle are averaged into one point (the
band-averaged estimators are in :mod:`analysis.frf.estimate`)."""

from __future__ import annotations

import numpy as np

from analysis.stimulus import PRTS

#: Peterka's frequency bands: (first, last) 1-based indices into the odd harmonics (1, 3, 5, ...) of the
#: PRTS cycle whose cross and auto spectra are averaged into one point. These eleven are those of the
#: Freiburg lab's analysis code (VittorioFreiburg/COMTEST, ANALYSIS/MATLAB/PRTS2020.m, derived from
#: Peterka's); on the 20 s cycle of the 80-state PRTS they give 0.05, 0.15, 0.30, ..., 2.2 Hz, the
#: frequencies of the human data in analysis/data.
PETERKA_BANDS = (
    (1, 1),
    (2, 2),
    (3, 4),
    (4, 5),
    (5, 7),
    (6, 9),
    (8, 11),
    (10, 13),
    (12, 16),
    (16, 20),
    (20, 25),
)
#: On the 60.5 s cycle of the 242-state PRTS the eleven bands end at 0.73 Hz. Six more, with the point
#: counts that code's comment gives for Peterka's 242-state analysis (8, 9, 10, 11, 13, 15), each starting
#: one index before the previous one ends (a reconstruction: the published index ranges were not found),
#: extend it to 2.36 Hz.
PETERKA_BANDS_242_EXTENSION = ((24, 31), (30, 38), (37, 46), (45, 55), (54, 66), (65, 79))


def peterka_bands(stimulus: PRTS) -> tuple[np.ndarray, ...]:
    """Harmonic numbers (of ``1 / stimulus.period_s``) of every Peterka band of a PRTS, in frequency order."""
    if not isinstance(stimulus, PRTS):
        raise ValueError(f"Peterka's bands are defined for a PRTS, got {type(stimulus).__name__}")
    ranges = PETERKA_BANDS + (PETERKA_BANDS_242_EXTENSION if stimulus.states == 242 else ())
    return tuple(2 * np.arange(first, last + 1) - 1 for first, last in ranges)

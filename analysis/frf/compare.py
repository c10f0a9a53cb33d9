"""Comparisons of FRF curves and their tables.

* :func:`rms_log_gain_error_db`, :func:`rms_phase_error_deg` — RMS differences between two curves on the
  same frequencies over a band (phase difference wrapped to (-180, 180], so unwrapping branches never
  matter).
* :func:`frf_table`, :func:`write_frf_csv` — ``freq_hz`` then ``<label>_gain_db, <label>_phase_deg`` per
  curve; :func:`reference_curve` picks the curve the others are compared with.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

import control
import numpy as np

from analysis.frf.curve import FRFCurve, _band_mask
from pipeline.run.files import atomic_write_text


def _ratio(curve: FRFCurve, reference: FRFCurve, band_hz) -> np.ndarray:
    for name, c in (("curve", curve), ("reference", reference)):
        if not isinstance(c, FRFCurve):
            raise ValueError(f"{name} must be an FRFCurve, got {type(c).__name__}")
    if curve.freq_hz.shape != reference.freq_hz.shape or not np.allclose(
        curve.freq_hz, reference.freq_hz, rtol=1e-9, atol=0.0
    ):
        raise ValueError(
            f"curves {curve.label!r} and {reference.label!r} are on different frequencies; evaluate the"
            " reference at curve.freq_hz"
        )
    # the reference on the curve's frequencies (equal within 1e-9, checked above) for python-control's ratio
    ratio = curve.frd / control.frd(reference.response, curve.omega)
    return ratio.frdata[0, 0][_band_mask(curve.freq_hz, band_hz)]


def rms_log_gain_error_db(curve: FRFCurve, reference: FRFCurve, band_hz=None) -> float:
    """RMS of ``20 log10(|H| / |H_ref|)`` (dB) over ``band_hz = (low, high)`` (inclusive; default all)."""
    r = _ratio(curve, reference, band_hz)
    return float(np.sqrt(np.mean((20.0 * np.log10(np.abs(r))) ** 2)))


def rms_phase_error_deg(curve: FRFCurve, reference: FRFCurve, band_hz=None) -> float:
    """RMS of the phase difference ``angle(H / H_ref)`` wrapped to (-180, 180] (degrees) over ``band_hz``."""
    r = _ratio(curve, reference, band_hz)
    return float(np.sqrt(np.mean(np.degrees(np.angle(r)) ** 2)))


def frf_table(
    curves: Sequence[FRFCurve], *, include_coherence: bool = False, phase_reference: str | None = None
) -> tuple[list[str], list[list]]:
    """Header and rows of a gain/phase table of curves sharing their frequencies.

    Columns: ``freq_hz``, then ``<label>_gain_db`` and ``<label>_phase_deg`` per curve (and
    ``<label>_coherence`` for curves that have one, if ``include_coherence``). Phases are the curves'
    unwrapped :attr:`FRFCurve.phase_deg`; with ``phase_reference`` (a label), every other curve's phase is
    put on the branch nearest that curve's (:meth:`FRFCurve.phase_deg_relative_to`).
    """
    curves = list(curves)
    if not curves:
        raise ValueError("need at least one curve")
    labels = [c.label for c in curves]
    if len(set(labels)) != len(labels):
        raise ValueError(f"curve labels must be distinct, got {labels}")
    f = curves[0].freq_hz
    for c in curves[1:]:
        if c.freq_hz.shape != f.shape or not np.allclose(c.freq_hz, f, rtol=1e-9, atol=0.0):
            raise ValueError(f"curve {c.label!r} is not on the frequencies of {curves[0].label!r}")
    ref = reference_curve(curves, phase_reference)
    header = ["freq_hz"]
    columns = [f]
    for c in curves:
        header += [f"{c.label}_gain_db", f"{c.label}_phase_deg"]
        columns += [c.gain_db, c.phase_deg if ref is None or c is ref else c.phase_deg_relative_to(ref)]
        if include_coherence and c.coherence is not None:
            header.append(f"{c.label}_coherence")
            columns.append(c.coherence)
    rows = [[float(col[i]) for col in columns] for i in range(f.size)]
    return header, rows


def reference_curve(curves: Sequence[FRFCurve], label: str | None) -> FRFCurve | None:
    """The curve called ``label`` among ``curves`` (None if ``label`` is None); error if absent."""
    if label is None:
        return None
    for c in curves:
        if c.label == label:
            return c
    raise ValueError(f"phase_reference {label!r} is not one of the curve labels {[c.label for c in curves]}")


def write_frf_csv(
    path, curves: Sequence[FRFCurve], *, include_coherence: bool = False, phase_reference: str | None = None
) -> Path:
    """Write :func:`frf_table` to a CSV file (full float precision) and return its path."""
    header, rows = frf_table(curves, include_coherence=include_coherence, phase_reference=phase_reference)
    path = Path(path)
    buffer = io.StringIO()
    w = csv.writer(buffer)
    w.writerow(header)
    w.writerows([[repr(x) for x in row] for row in rows])
    atomic_write_text(path, buffer.getvalue())
    return path

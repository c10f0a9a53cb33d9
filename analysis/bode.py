"""Bode figures of :class:`~analysis.frf.curve.FRFCurve` objects (plotting only; no computation).

:func:`bode_figure` overlays any number of curves (Peterka's model, the linearized SNS loop, empirical
estimates) on a gain (dB) and phase (degrees) panel against frequency in Hz (log axis), with a third
coherence panel when any curve carries coherence. Curves with coherence (empirical) are drawn as markers,
with their 95 % limits as error bars when they carry them, the others as lines, unless ``styles`` says
otherwise; :class:`Envelope` shades a band (e.g. human mean ± 2 SD). :func:`save_figure` writes PNG and
SVG.

The figure is a bare ``matplotlib.figure.Figure`` (no pyplot state), so this works headless.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from analysis.frf.compare import reference_curve
from analysis.frf.curve import FRFCurve
from pipeline.run.files import atomic_write_figure

__all__ = ["Envelope", "bode_figure", "save_figure"]


@dataclass(frozen=True)
class Envelope:
    """A shaded gain and phase range at some frequencies (e.g. a human group's mean ± 2 SD)."""

    label: str
    freq_hz: np.ndarray
    gain_range: tuple[np.ndarray, np.ndarray]  # output unit per input unit, lower and upper
    phase_range_deg: tuple[np.ndarray, np.ndarray]
    color: str = "0.75"


def bode_figure(
    curves: Sequence[FRFCurve],
    *,
    title: str | None = None,
    show_coherence: bool | None = None,
    styles: Mapping[str, Mapping] | None = None,
    band_hz: tuple[float, float] | None = None,
    phase_reference: str | None = None,
    envelopes: Sequence[Envelope] = (),
) -> Figure:
    """Overlay Bode plots of several curves.

    Parameters
    ----------
    curves : sequence of FRFCurve
        Curves to draw; their labels become the legend.
    title : str, optional
        Figure title.
    show_coherence : bool, optional
        Add a coherence panel; default: if any curve has coherence.
    styles : mapping, optional
        ``{label: matplotlib line kwargs}`` overriding the default style of a curve.
    band_hz : (float, float), optional
        Shade this frequency band (e.g. Peterka's 0.017–2.23 Hz) on every panel.
    phase_reference : str, optional
        Label of a curve (normally a model evaluated on a dense grid spanning the others) whose unwrapped
        phase fixes the 360° branch of every other curve's phase (see
        :meth:`~analysis.frf.curve.FRFCurve.phase_deg_relative_to`); keeps noisy empirical phases from
        slipping by multiples of 360°. Default: each curve unwrapped on its own.
    envelopes : sequence of Envelope
        Shaded gain and phase ranges drawn beneath the curves.

    Returns
    -------
    matplotlib.figure.Figure
        Axes in order gain, phase[, coherence]; each curve adds one line per panel it appears in.
    """
    curves = list(curves)
    if not curves or not all(isinstance(c, FRFCurve) for c in curves):
        raise ValueError("curves must be a non-empty sequence of FRFCurve")
    labels = [c.label for c in curves]
    if len(set(labels)) != len(labels):
        raise ValueError(f"curve labels must be distinct, got {labels}")
    styles = dict(styles or {})
    unknown = sorted(set(styles) - set(labels))
    if unknown:
        raise ValueError(f"styles given for unknown curve labels {unknown}; labels are {labels}")
    ref = reference_curve(curves, phase_reference)
    has_coh = any(c.coherence is not None for c in curves)
    if show_coherence is None:
        show_coherence = has_coh
    n_rows = 3 if show_coherence else 2
    fig = Figure(figsize=(7.0, 2.6 * n_rows), layout="constrained")
    axes = fig.subplots(n_rows, 1, sharex=True)
    ax_gain, ax_phase = axes[0], axes[1]
    for e in envelopes:
        lo, hi = (20.0 * np.log10(np.maximum(g, 1e-12)) for g in e.gain_range)
        ax_gain.fill_between(e.freq_hz, lo, hi, color=e.color, alpha=0.5, linewidth=0, label=e.label)
        ax_phase.fill_between(e.freq_hz, *e.phase_range_deg, color=e.color, alpha=0.5, linewidth=0)
    for c in curves:
        style = {"marker": "o", "markersize": 3, "linestyle": "none"} if c.coherence is not None else {}
        style.update(styles.get(c.label, {}))
        style.setdefault("label", c.label)
        phase = c.phase_deg if ref is None or c is ref else c.phase_deg_relative_to(ref)
        if c.confidence_radius is not None:
            lo, hi = c.gain_limits
            gain_err = [
                c.gain_db - 20.0 * np.log10(np.maximum(lo, c.gain * 1e-3)),
                20.0 * np.log10(hi) - c.gain_db,
            ]
            container = ax_gain.errorbar(
                c.freq_hz, c.gain_db, yerr=gain_err, capsize=2, elinewidth=0.7, **style
            )
            style["color"] = container.lines[0].get_color()
            ax_phase.errorbar(
                c.freq_hz, phase, yerr=c.phase_half_width_deg, capsize=2, elinewidth=0.7, **style
            )
        else:
            (line,) = ax_gain.semilogx(c.freq_hz, c.gain_db, **style)
            style["color"] = line.get_color()
            ax_phase.semilogx(c.freq_hz, phase, **style)
        if show_coherence and c.coherence is not None:
            axes[2].semilogx(c.freq_hz, c.coherence, **style)
    for ax in axes:
        ax.set_xscale("log")
    ax_gain.set_ylabel("gain (dB)")
    ax_phase.set_ylabel("phase (deg)")
    if show_coherence:
        axes[2].set_ylabel("coherence")
        axes[2].set_ylim(0.0, 1.05)
    axes[-1].set_xlabel("frequency (Hz)")
    if band_hz is not None:
        lo, hi = (float(x) for x in band_hz)
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"band_hz must be (low, high) with 0 < low < high, got {band_hz!r}")
        for ax in axes:
            ax.axvspan(lo, hi, color="0.92", zorder=0)
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    if envelopes or any(c.confidence_radius is not None for c in curves):
        # scale the gain to the curves: an envelope's or a limit's lower edge can reach zero (-inf dB)
        gains = np.concatenate([c.gain_db for c in curves])
        ax_gain.set_ylim(np.min(gains) - 6.0, np.max(gains) + 6.0)
    ax_gain.legend(loc="best", fontsize="x-small", ncol=2 if len(curves) + len(envelopes) > 5 else 1)
    if title:
        fig.suptitle(title)
    return fig


def save_figure(fig: Figure, path_stem) -> tuple[Path, Path]:
    """Save ``fig`` as ``<path_stem>.png`` and ``<path_stem>.svg``; return both paths.

    ``path_stem`` must not carry a suffix; its directory must exist.
    """
    if not isinstance(fig, Figure):
        raise ValueError(f"fig must be a matplotlib Figure, got {type(fig).__name__}")
    stem = Path(path_stem)
    if stem.suffix:
        raise ValueError(f"path_stem must have no suffix (PNG and SVG are both written), got {str(stem)!r}")
    if not stem.parent.is_dir():
        raise ValueError(f"directory {str(stem.parent)!r} does not exist")
    png, svg = stem.with_suffix(".png"), stem.with_suffix(".svg")
    atomic_write_figure(fig, png, dpi=150)
    atomic_write_figure(fig, svg)
    return png, svg

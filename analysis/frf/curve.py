"""The frequency-response curve every FRF of the analysis is: :class:`FRFCurve`, a labelled SISO
``control.FrequencyResponseData`` with the statistics of its estimate (coherence, confidence radius, input
amplitude, averages). Model curves come from :meth:`FRFCurve.from_frd` / :meth:`FRFCurve.from_system`;
empirical ones from :mod:`analysis.frf.estimate` and :mod:`analysis.frf.bands`. Also the phase unwrapping
and the response to an angle input of a system driven by the angle and its velocity. Compute only;
plotting is in :mod:`analysis.bode`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np

_LABEL_RE = re.compile(r"^[A-Za-z0-9_.+-]+$")


def unwrap_phase_deg(response, anchor_deg: float = 0.0) -> np.ndarray:
    """Phase of a complex response along frequency (degrees), unwrapped and anchored.

    The phase is unwrapped along the array (frequencies must be increasing and fine enough that the true
    phase changes by less than 180° between neighbours), then shifted by a multiple of 360° so that the
    first value lies in ``(anchor_deg - 180, anchor_deg + 180]``.
    """
    h = np.asarray(response, dtype=complex)
    if h.ndim != 1:
        raise ValueError(f"response must be 1-D, got shape {h.shape}")
    ph = np.degrees(np.unwrap(np.angle(h)))
    if ph.size:
        shift = 360.0 * np.ceil((ph[0] - anchor_deg - 180.0) / 360.0)
        ph = ph - shift
    return ph


@dataclass(frozen=True)
class FRFCurve:
    """A labelled SISO frequency response and the statistics of its estimate.

    The response itself (frequencies in rad/s and complex output/input ratios) is a python-control
    ``FrequencyResponseData`` (:attr:`frd`), so that model and estimate are one kind of object and their
    algebra is python-control's; the curve adds what an estimate knows beside it. Build one with
    :meth:`from_frd` or :meth:`from_system` (models) or :meth:`from_arrays` (measured values).

    Parameters
    ----------
    label : str
        Short name, used in tables and legends (letters, digits, ``_ . + -``).
    frd : control.FrequencyResponseData
        SISO, continuous time, at strictly increasing frequencies > 0 (rad/s), finite response.
    coherence : array_like, optional
        Magnitude-squared coherence in [0, 1] (NaN where undefined); empirical curves only.
    input_amplitude : array_like, optional
        Amplitude of the input sinusoid at each frequency (input unit); empirical curves only.
    n_averages : int, optional
        Number of cycles/periods averaged (empirical curves).
    method : str
        How the curve was obtained (e.g. ``"model"``, ``"prts-cycle-average"``).
    confidence_radius : array_like, optional
        Radius ``r`` of the 95 % confidence region of the complex response at each frequency (output unit per
        input unit): the gain lies in ``|H| ± r`` and the phase in ``± asin(r / |H|)`` (Peterka's estimate;
        :func:`estimate_band_frequency_response`). NaN where undefined.
    """

    label: str
    frd: control.FrequencyResponseData
    coherence: np.ndarray | None = None
    input_amplitude: np.ndarray | None = None
    n_averages: int | None = None
    method: str = "model"
    confidence_radius: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.label, str) or not _LABEL_RE.match(self.label):
            raise ValueError(
                f"label must be a non-empty string of letters, digits, _ . + -; got {self.label!r}"
            )
        frd = self.frd
        if not isinstance(frd, control.FrequencyResponseData) or not frd.issiso() or not frd.isctime():
            raise ValueError(
                f"frd of curve {self.label!r} must be a SISO continuous-time control.FrequencyResponseData,"
                f" got {frd!r:.80}"
            )
        f = self.freq_hz
        if f.size == 0:
            raise ValueError(f"curve {self.label!r} has no frequencies")
        if not np.all(np.isfinite(f)) or np.any(f <= 0) or np.any(np.diff(f) <= 0):
            raise ValueError(f"freq_hz must be finite, > 0 and strictly increasing (curve {self.label!r})")
        h = self.response
        if not np.all(np.isfinite(h)):
            raise ValueError(
                f"response of curve {self.label!r} has non-finite values at {f[~np.isfinite(h)][:3]} Hz"
            )
        for name in ("coherence", "input_amplitude", "confidence_radius"):
            v = getattr(self, name)
            if v is not None:
                v = np.asarray(v, dtype=float)
                if v.shape != f.shape:
                    raise ValueError(f"{name} must have the shape of freq_hz {f.shape}, got {v.shape}")
                object.__setattr__(self, name, v)

    @classmethod
    def from_arrays(cls, label: str, freq_hz, response, **statistics) -> FRFCurve:
        """A curve of complex ``response`` values at ``freq_hz`` (Hz); ``statistics`` as the fields."""
        f = np.asarray(freq_hz, dtype=float)
        h = np.asarray(response, dtype=complex)
        if f.ndim != 1 or f.size == 0 or h.shape != f.shape:
            raise ValueError(
                f"freq_hz {f.shape} and response {h.shape} must be 1-D of the same non-zero length"
            )
        return cls(label, control.frd(h, 2.0 * np.pi * f), **statistics)

    @classmethod
    def from_frd(
        cls, label: str, frd: control.FrequencyResponseData, output=0, input=0, **statistics
    ) -> FRFCurve:
        """The curve of one output/input pair (indices or signal names) of a ``FrequencyResponseData``."""
        if not isinstance(frd, control.FrequencyResponseData):
            raise ValueError(f"frd must be a control.FrequencyResponseData, got {type(frd).__name__}")
        i = _signal_index(frd.output_labels, output, "output")
        j = _signal_index(frd.input_labels, input, "input")
        return cls(label, frd[i, j], **statistics)

    @classmethod
    def from_system(cls, label: str, sys: control.LTI, freq_hz, output=0, input=0, **statistics) -> FRFCurve:
        """The curve of one output/input pair of a python-control system evaluated at ``freq_hz`` (Hz)."""
        if not isinstance(sys, control.LTI) or isinstance(sys, control.FrequencyResponseData):
            raise ValueError(
                f"sys must be a python-control LTI system (use from_frd for frequency response data), got"
                f" {type(sys).__name__}"
            )
        # checked here, not only by the curve: control.frd sorts a system's frequencies without a word
        f = np.asarray(freq_hz, dtype=float)
        if (
            f.ndim != 1
            or f.size == 0
            or not np.all(np.isfinite(f))
            or np.any(f <= 0)
            or np.any(np.diff(f) <= 0)
        ):
            raise ValueError("freq_hz must be a non-empty, finite, positive, strictly increasing 1-D array")
        return cls.from_frd(label, control.frd(sys, 2.0 * np.pi * f), output, input, **statistics)

    @property
    def omega(self) -> np.ndarray:
        """Frequencies (rad/s), those of :attr:`frd`."""
        return self.frd.omega

    @property
    def freq_hz(self) -> np.ndarray:
        """Frequencies (Hz)."""
        return self.frd.omega / (2.0 * np.pi)

    @property
    def response(self) -> np.ndarray:
        """Complex output/input ratio at each frequency (e.g. rad/rad)."""
        return self.frd.frdata[0, 0]

    @property
    def gain(self) -> np.ndarray:
        """``|H|`` (output unit per input unit)."""
        return np.abs(self.response)

    @property
    def gain_db(self) -> np.ndarray:
        """``20 log10 |H|`` (dB)."""
        return 20.0 * np.log10(self.gain)

    @property
    def gain_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper 95 % confidence limits of the gain (needs :attr:`confidence_radius`)."""
        r = self._radius()
        return np.maximum(self.gain - r, 0.0), self.gain + r

    @property
    def phase_half_width_deg(self) -> np.ndarray:
        """Half width of the 95 % confidence interval of the phase (degrees; 180 where ``r >= |H|``)."""
        ratio = self._radius() / self.gain
        with np.errstate(invalid="ignore"):
            return np.where(ratio < 1.0, np.degrees(np.arcsin(np.minimum(ratio, 1.0))), 180.0)

    def _radius(self) -> np.ndarray:
        if self.confidence_radius is None:
            raise ValueError(f"curve {self.label!r} has no confidence limits")
        return self.confidence_radius

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase (degrees), the lowest frequency in (-180, 180] (see :func:`unwrap_phase_deg`)."""
        return unwrap_phase_deg(self.response)

    def phase_deg_relative_to(self, reference: FRFCurve) -> np.ndarray:
        """Phase (degrees) on the 360° branch nearest to ``reference``'s unwrapped phase.

        Robust where :attr:`phase_deg` is not: for noisy, low-coherence points plain unwrapping can slip by
        multiples of 360°, whereas here every point keeps its own wrapped difference to the reference
        (within ±180°). The reference phase is interpolated linearly in log frequency, so the two curves
        need not share frequencies, but this curve's frequencies must lie within the reference's span.
        """
        if not isinstance(reference, FRFCurve):
            raise ValueError(f"reference must be an FRFCurve, got {type(reference).__name__}")
        lo, hi = reference.freq_hz[0], reference.freq_hz[-1]
        if self.freq_hz[0] < lo * (1 - 1e-9) or self.freq_hz[-1] > hi * (1 + 1e-9):
            raise ValueError(
                f"curve {self.label!r} spans {self.freq_hz[0]:g}..{self.freq_hz[-1]:g} Hz, outside the"
                f" reference {reference.label!r} ({lo:g}..{hi:g} Hz)"
            )
        ref = np.interp(np.log(self.freq_hz), np.log(reference.freq_hz), reference.phase_deg)
        diff = np.degrees(np.angle(self.response * np.exp(-1j * np.radians(ref))))
        return ref + diff

    def in_band(self, band_hz: tuple[float, float]) -> FRFCurve:
        """The part of the curve with ``band_hz[0] <= f <= band_hz[1]``."""
        return self.select(_band_mask(self.freq_hz, band_hz))

    def select(self, mask) -> FRFCurve:
        """The points where the boolean ``mask`` (one per frequency) is true, with their statistics."""
        mask = np.asarray(mask)
        if mask.dtype != bool or mask.shape != self.omega.shape:
            raise ValueError(
                f"mask must be boolean of shape {self.omega.shape}, got {mask.dtype} {mask.shape}"
            )

        def sub(v):
            return None if v is None else v[mask]

        return FRFCurve(
            self.label,
            control.frd(self.response[mask], self.omega[mask]),
            sub(self.coherence),
            sub(self.input_amplitude),
            self.n_averages,
            self.method,
            sub(self.confidence_radius),
        )


def angle_response(
    frd: control.FrequencyResponseData, angle: str = "platform_angle", velocity: str = "platform_velocity"
) -> control.FrequencyResponseData:
    """Response to an angle input alone, of a system driven by the angle and its velocity (s times it):
    ``H = H_angle + s H_velocity``, the other inputs dropped."""
    s = control.frd(1j * frd.omega, frd.omega)
    both = frd[:, angle] + frd[:, velocity] * s
    return control.frd(both.frdata, frd.omega, inputs=[angle], outputs=frd.output_labels)


def _signal_index(labels: Sequence[str], key, kind: str) -> int:
    if isinstance(key, str):
        if key not in labels:
            raise ValueError(f"unknown {kind} {key!r}; available: {list(labels)}")
        return list(labels).index(key)
    if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or not 0 <= key < len(labels):
        raise ValueError(f"{kind} index must be in 0..{len(labels) - 1}, got {key!r}")
    return int(key)


def _band_mask(freq_hz: np.ndarray, band_hz) -> np.ndarray:
    if band_hz is None:
        return np.ones(freq_hz.shape, dtype=bool)
    lo, hi = (float(x) for x in band_hz)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise ValueError(f"band_hz must be (low, high) with 0 <= low < high, got {band_hz!r}")
    mask = (freq_hz >= lo * (1 - 1e-12)) & (freq_hz <= hi * (1 + 1e-12))
    if not np.any(mask):
        raise ValueError(
            f"no frequency in band {band_hz!r} Hz (curve spans {freq_hz[0]:g}..{freq_hz[-1]:g} Hz)"
        )
    return mask

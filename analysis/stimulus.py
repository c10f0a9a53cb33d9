"""Platform stimuli for frequency-response experiments: a PRTS like Peterka's, multisines and sine sequences.

Every stimulus is a small frozen dataclass with ``position(t)`` and ``velocity(t)`` (vectorized over time in
seconds; position in the unit of the requested amplitude, normally rad) and the frequencies it excites.
The estimators in :mod:`analysis.frf.estimate` read the same objects, so the stimulus description travels with
the data.

* :class:`PRTS` — Peterka's pseudorandom ternary sequence: a 242-state (or 80-state) ternary m-sequence
  defines the platform *velocity* (states of ``state_duration_s``, default 0.25 s, so a 60.5 s or 20 s
  cycle); the position is its integral, scaled to the requested peak-to-peak amplitude. Energy only at odd
  harmonics of the cycle's fundamental.
* :class:`Multisine` — a periodic sum of sinusoids at integer harmonics of ``1/period_s``.
* :class:`SineSequence` — one sinusoid after another, each for a whole number of its own periods
  (transient periods to discard, then analysis periods).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Multisine",
    "PRTS",
    "SineSequence",
    "harmonic_frequencies",
    "multisine",
    "sample_times",
    "ternary_m_sequence",
]

#: Peterka's ternary shift registers, by sequence length: (register length n, feedback taps) with the
#: recurrence x_k = sum_j taps[j] * x_(k-1-j) (mod 3). 242 states (Peterka 2002): x_k = x_(k-3) - x_(k-4)
#: - x_(k-5); 80 states (the 20 s cycle of the Freiburg lab's analysis code): x_k = -x_(k-3) + x_(k-4).
PRTS_REGISTERS = {242: (5, (0, 0, 1, -1, -1)), 80: (4, (0, 0, -1, 1))}


def _positive(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return x


def _times(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite (found NaN or inf)")
    return t


def ternary_m_sequence(states: int = 242) -> np.ndarray:
    """Peterka's ternary maximum-length sequence of ``states`` (242 or 80) states, values in {-1, 0, +1}.

    The shift register of :data:`PRTS_REGISTERS` starts from the seed (0, ..., 0, 1) (the oldest state 1,
    as in the Freiburg lab's ``pseudogen3``), every new state is the feedback sum mod 3, and the states map
    0 -> 0, 1 -> +1, 2 -> -1. The sequence is then rotated to the first starting state for which a position
    that starts at 0 has the smallest cycle mean, half a step (Peterka's starting phase is not published;
    a rotation satisfies the same recurrence).

    Returns
    -------
    numpy.ndarray of int, shape (states,)
    """
    if states not in PRTS_REGISTERS:
        raise ValueError(f"states must be one of {sorted(PRTS_REGISTERS)}, got {states!r}")
    n, taps = PRTS_REGISTERS[states]
    register = [0] * (n - 1) + [1]  # newest first
    symbols = []
    for _ in range(states):
        new = int(np.dot(taps, register)) % 3
        symbols.append(new)
        register = [new, *register[:-1]]
    seq = np.array([0, 1, -1])[np.array(symbols)]
    # cycle mean of the piecewise-linear position of every rotation, in state units; first smallest
    means = [np.mean(np.cumsum(np.roll(seq, -r)) - 0.5 * np.roll(seq, -r)) for r in range(states)]
    smallest = np.min(np.abs(means))
    first = int(np.flatnonzero(np.abs(means) < smallest + 1e-9)[0])
    return np.roll(seq, -first)


@dataclass(frozen=True)
class PRTS:
    """Pseudorandom ternary sequence stimulus: Peterka's support-surface rotation.

    Parameters
    ----------
    peak_to_peak : float
        Peak-to-peak amplitude of the position (e.g. rad), > 0.
    states : int
        Sequence length: 242 (Peterka 2002; 60.5 s cycle at 0.25 s) or 80 (20 s cycle, the stimulus of the
        human reference data in analysis/data).
    state_duration_s : float
        Duration of one sequence state (s); Peterka: 0.25 s.

    Notes
    -----
    The velocity is ``v_step * seq[k]`` during state ``k`` with ``v_step = peak_to_peak / (span_states *
    state_duration_s)``, where ``span_states`` (17 for 242 states, 9 for 80) is the peak-to-peak span of the
    cumulative sum of the sequence in state units. The position starts at 0 at ``t = 0``, is continuous and
    piecewise linear, periodic with :attr:`period_s`, and has a cycle mean of ±``v_step *
    state_duration_s / 2``; apart from that mean it has energy only at odd harmonics of ``1 / period_s``.
    """

    peak_to_peak: float
    states: int = 242
    state_duration_s: float = 0.25
    sequence: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "peak_to_peak", _positive("peak_to_peak", self.peak_to_peak))
        object.__setattr__(self, "state_duration_s", _positive("state_duration_s", self.state_duration_s))
        seq = ternary_m_sequence(self.states)
        seq.setflags(write=False)
        object.__setattr__(self, "sequence", seq)

    @property
    def period_s(self) -> float:
        """Cycle length (s)."""
        return self.states * self.state_duration_s

    @property
    def span_states(self) -> int:
        """Peak-to-peak span of the integrated sequence, in state units (17 for 242 states, 9 for 80)."""
        p = np.concatenate([[0], np.cumsum(self.sequence)])
        return int(p.max() - p.min())

    @property
    def velocity_step(self) -> float:
        """Velocity magnitude of a non-zero state (amplitude unit per second)."""
        return self.peak_to_peak / (self.span_states * self.state_duration_s)

    def velocity(self, t) -> np.ndarray:
        """Platform velocity at times ``t`` (s): piecewise constant, right-continuous (up to rounding of ``t``
        at the state boundaries)."""
        t = _times(t)
        k = np.floor(np.mod(t, self.period_s) / self.state_duration_s).astype(int) % self.states
        return self.velocity_step * self.sequence[k]

    def position(self, t) -> np.ndarray:
        """Platform position at times ``t`` (s): the exact integral of :meth:`velocity`, 0 at ``t = 0``."""
        t = _times(t)
        knots = np.concatenate([[0.0], np.cumsum(self.sequence)]) * self.velocity_step * self.state_duration_s
        tau = np.mod(t, self.period_s)
        k = np.minimum(np.floor(tau / self.state_duration_s).astype(int), self.states - 1)
        return knots[k] + self.velocity_step * self.sequence[k] * (tau - k * self.state_duration_s)

    def excited_harmonics(self, max_freq_hz: float) -> np.ndarray:
        """Odd harmonic numbers ``k`` (frequency ``k / period_s``) up to ``max_freq_hz``.

        Harmonics that are multiples of the sequence length (where the zero-order hold of the states has a
        spectral zero) are excluded.
        """
        fmax = _positive("max_freq_hz", max_freq_hz)
        k = np.arange(1, int(math.floor(fmax * self.period_s * (1 + 1e-12))) + 1, 2)
        k = k[k % self.states != 0]
        if k.size == 0:
            raise ValueError(
                f"max_freq_hz={fmax!r} is below the PRTS fundamental 1/{self.period_s:g} Hz = "
                f"{1.0 / self.period_s:.4g} Hz"
            )
        return k

    def excited_freq_hz(self, max_freq_hz: float) -> np.ndarray:
        """Frequencies (Hz) of :meth:`excited_harmonics`."""
        return self.excited_harmonics(max_freq_hz) / self.period_s


@dataclass(frozen=True)
class Multisine:
    """Periodic sum of sinusoids ``sum_k A_k sin(2 pi n_k t / T + phi_k)``.

    Parameters
    ----------
    period_s : float
        Common period ``T`` (s).
    harmonics : sequence of int
        Strictly increasing positive harmonic numbers ``n_k`` (frequency ``n_k / T``).
    amplitudes : sequence of float
        ``A_k`` (> 0, e.g. rad), one per harmonic.
    phases_rad : sequence of float
        ``phi_k`` (rad), one per harmonic.
    """

    period_s: float
    harmonics: tuple[int, ...]
    amplitudes: tuple[float, ...]
    phases_rad: tuple[float, ...]

    def __post_init__(self):
        object.__setattr__(self, "period_s", _positive("period_s", self.period_s))
        h = np.asarray(self.harmonics)
        if h.ndim != 1 or h.size == 0 or not np.issubdtype(h.dtype, np.integer):
            raise ValueError(f"harmonics must be a non-empty sequence of integers, got {self.harmonics!r}")
        if np.any(h < 1) or np.any(np.diff(h) <= 0):
            raise ValueError(f"harmonics must be positive and strictly increasing, got {self.harmonics!r}")
        a = np.asarray(self.amplitudes, dtype=float)
        p = np.asarray(self.phases_rad, dtype=float)
        if a.shape != h.shape or p.shape != h.shape:
            raise ValueError(
                f"amplitudes ({a.shape}) and phases_rad ({p.shape}) must match harmonics ({h.shape})"
            )
        if not (np.all(np.isfinite(a)) and np.all(a > 0)):
            raise ValueError(f"amplitudes must be finite and > 0, got {self.amplitudes!r}")
        if not np.all(np.isfinite(p)):
            raise ValueError(f"phases_rad must be finite, got {self.phases_rad!r}")
        object.__setattr__(self, "harmonics", tuple(int(x) for x in h))
        object.__setattr__(self, "amplitudes", tuple(float(x) for x in a))
        object.__setattr__(self, "phases_rad", tuple(float(x) for x in p))

    def excited_harmonics(self, max_freq_hz: float | None = None) -> np.ndarray:
        """Harmonic numbers of the components (up to ``max_freq_hz`` if given)."""
        h = np.array(self.harmonics)
        if max_freq_hz is not None:
            h = h[h / self.period_s <= _positive("max_freq_hz", max_freq_hz) * (1 + 1e-12)]
            if h.size == 0:
                raise ValueError(f"no multisine component at or below max_freq_hz={max_freq_hz!r}")
        return h

    def excited_freq_hz(self, max_freq_hz: float | None = None) -> np.ndarray:
        """Component frequencies (Hz)."""
        return self.excited_harmonics(max_freq_hz) / self.period_s

    def _args(self, t):
        t = _times(t)
        w = 2.0 * np.pi * np.array(self.harmonics) / self.period_s
        return t, w, np.array(self.amplitudes), np.array(self.phases_rad)

    def position(self, t) -> np.ndarray:
        """Position at times ``t`` (s)."""
        t, w, a, p = self._args(t)
        return np.sin(np.multiply.outer(t, w) + p) @ a

    def velocity(self, t) -> np.ndarray:
        """Velocity at times ``t`` (s) (amplitude unit per second)."""
        t, w, a, p = self._args(t)
        return np.cos(np.multiply.outer(t, w) + p) @ (a * w)


def harmonic_frequencies(f_min_hz: float, f_max_hz: float, period_s: float, n: int) -> np.ndarray:
    """About ``n`` log-spaced harmonic numbers of ``1 / period_s`` between ``f_min_hz`` and ``f_max_hz``.

    Returns the distinct harmonic numbers (so possibly fewer than ``n`` at the low end); multiply by
    ``1 / period_s`` for the frequencies in Hz.
    """
    f_min_hz, f_max_hz, period_s = (
        _positive(k, v) for k, v in [("f_min_hz", f_min_hz), ("f_max_hz", f_max_hz), ("period_s", period_s)]
    )
    if f_max_hz <= f_min_hz:
        raise ValueError(f"f_max_hz ({f_max_hz!r}) must exceed f_min_hz ({f_min_hz!r})")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    k_min = max(1, math.ceil(f_min_hz * period_s - 1e-9))
    k_max = math.floor(f_max_hz * period_s + 1e-9)
    if k_max < k_min:
        raise ValueError(
            f"no harmonic of 1/{period_s:g} Hz lies in [{f_min_hz:g}, {f_max_hz:g}] Hz; lengthen period_s"
        )
    k = np.unique(np.round(np.geomspace(k_min, k_max, n)).astype(int))
    return k


def multisine(
    freq_hz: Sequence[float],
    period_s: float,
    amplitude: float | Sequence[float],
    phases: str | Sequence[float] = "schroeder",
) -> Multisine:
    """Build a :class:`Multisine` from frequencies that are exact harmonics of ``1 / period_s``.

    Parameters
    ----------
    freq_hz : sequence of float
        Component frequencies (Hz); each ``f * period_s`` must be an integer (within 1e-9).
    period_s : float
        Common period (s).
    amplitude : float or sequence of float
        Amplitude of each component (same unit as the position), scalar or one per component.
    phases : {"schroeder", "zero"} or sequence of float
        Schroeder phases ``-pi k (k - 1) / K`` (k = 1..K, low crest factor), zero phases, or explicit
        phases in rad.
    """
    period_s = _positive("period_s", period_s)
    f = np.asarray(freq_hz, dtype=float)
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)):
        raise ValueError(f"freq_hz must be a non-empty 1-D sequence of finite values, got {freq_hz!r}")
    n = f * period_s
    bad = np.abs(n - np.round(n)) > 1e-9 * np.maximum(1.0, n)
    if np.any(bad):
        raise ValueError(
            f"freq_hz {f[bad][:3].tolist()} are not integer harmonics of 1/period_s ="
            f" {1.0 / period_s:.6g} Hz; use harmonic_frequencies() to choose them"
        )
    k = np.round(n).astype(int)
    amps = np.broadcast_to(np.asarray(amplitude, dtype=float), k.shape)
    if isinstance(phases, str):
        if phases == "schroeder":
            idx = np.arange(1, k.size + 1)
            ph = -np.pi * idx * (idx - 1) / k.size
        elif phases == "zero":
            ph = np.zeros(k.size)
        else:
            raise ValueError(f"phases must be 'schroeder', 'zero' or a sequence of floats, got {phases!r}")
    else:
        ph = np.asarray(phases, dtype=float)
    return Multisine(period_s=period_s, harmonics=tuple(k), amplitudes=tuple(amps), phases_rad=tuple(ph))


@dataclass(frozen=True)
class SineSequence:
    """Sinusoids played one after another, each for a whole number of its own periods.

    Segment ``i`` starts at ``t_i`` (the sum of the previous segments' durations) and is
    ``A_i sin(2 pi f_i (t - t_i))`` for ``n_i + analysis_periods`` periods, where the transient part is
    ``n_i = max(transient_periods, ceil(min_transient_s * f_i))`` periods. The position is continuous
    (every segment starts and ends at zero) but the velocity jumps at segment boundaries, which is why the
    transient periods of every segment are discarded; ``min_transient_s`` makes the discarded time long
    enough for the slowest closed-loop mode even at high frequencies.

    Parameters
    ----------
    freq_hz : sequence of float
        Distinct frequencies (Hz), > 0, in the order played.
    amplitudes : float or sequence of float
        Amplitude(s) (e.g. rad), > 0.
    transient_periods : int
        Minimum number of periods discarded at the start of each segment (>= 0).
    analysis_periods : int
        Periods analysed per segment (>= 1; >= 2 for a coherence estimate).
    min_transient_s : float
        Minimum discarded time per segment (s, >= 0).
    """

    freq_hz: tuple[float, ...]
    amplitudes: tuple[float, ...] | float
    transient_periods: int = 2
    analysis_periods: int = 4
    min_transient_s: float = 0.0

    def __post_init__(self):
        f = np.asarray(self.freq_hz, dtype=float)
        if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise ValueError(
                f"freq_hz must be a non-empty sequence of finite values > 0, got {self.freq_hz!r}"
            )
        if np.unique(f).size != f.size:
            raise ValueError(f"freq_hz must not repeat a frequency, got {self.freq_hz!r}")
        a = np.broadcast_to(np.asarray(self.amplitudes, dtype=float), f.shape)
        if not (np.all(np.isfinite(a)) and np.all(a > 0)):
            raise ValueError(f"amplitudes must be finite and > 0, got {self.amplitudes!r}")
        for name in ("transient_periods", "analysis_periods"):
            v = getattr(self, name)
            lo = 0 if name == "transient_periods" else 1
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        m = float(self.min_transient_s)
        if not (math.isfinite(m) and m >= 0.0):
            raise ValueError(f"min_transient_s must be finite and >= 0, got {self.min_transient_s!r}")
        object.__setattr__(self, "min_transient_s", m)
        object.__setattr__(self, "freq_hz", tuple(float(x) for x in f))
        object.__setattr__(self, "amplitudes", tuple(float(x) for x in a))

    @property
    def transient_periods_per_segment(self) -> np.ndarray:
        """Number of discarded periods of every segment."""
        f = np.array(self.freq_hz)
        by_time = np.ceil(self.min_transient_s * f - 1e-9).astype(int)
        return np.maximum(self.transient_periods, by_time)

    def _durations(self) -> np.ndarray:
        return (self.transient_periods_per_segment + self.analysis_periods) / np.array(self.freq_hz)

    @property
    def segment_starts_s(self) -> np.ndarray:
        """Start time of every segment (s)."""
        return np.concatenate([[0.0], np.cumsum(self._durations())[:-1]])

    @property
    def duration_s(self) -> float:
        """Total duration of the sequence (s)."""
        return float(np.sum(self._durations()))

    def analysis_windows(self) -> list[tuple[float, float, float]]:
        """``(freq_hz, t_start, t_end)`` of the analysed part of each segment (s)."""
        out = []
        for f, t0, n_tr in zip(
            self.freq_hz, self.segment_starts_s, self.transient_periods_per_segment, strict=True
        ):
            a = t0 + n_tr / f
            out.append((f, float(a), float(a + self.analysis_periods / f)))
        return out

    def excited_freq_hz(self, max_freq_hz: float | None = None) -> np.ndarray:
        """The segment frequencies (Hz), in the order played."""
        f = np.array(self.freq_hz)
        return f if max_freq_hz is None else f[f <= _positive("max_freq_hz", max_freq_hz)]

    def _segment(self, t):
        t = _times(t)
        starts = self.segment_starts_s
        i = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
        inside = (t >= 0.0) & (t < self.duration_s)
        f = np.array(self.freq_hz)[i]
        a = np.array(self.amplitudes)[i]
        return t - starts[i], f, a, inside

    def position(self, t) -> np.ndarray:
        """Position at times ``t`` (s); zero before 0 and after :attr:`duration_s`."""
        tau, f, a, inside = self._segment(t)
        return np.where(inside, a * np.sin(2.0 * np.pi * f * tau), 0.0)

    def velocity(self, t) -> np.ndarray:
        """Velocity at times ``t`` (s); zero outside the sequence."""
        tau, f, a, inside = self._segment(t)
        return np.where(inside, 2.0 * np.pi * f * a * np.cos(2.0 * np.pi * f * tau), 0.0)


def sample_times(duration_s: float, dt_s: float) -> np.ndarray:
    """Uniform sample times ``k * dt_s`` for ``0 <= t < duration_s`` (s), computed without accumulation.

    ``duration_s / dt_s`` must be an integer (within 1e-9), so that a record of whole cycles has no
    partial sample at its end.
    """
    duration_s, dt_s = _positive("duration_s", duration_s), _positive("dt_s", dt_s)
    n = duration_s / dt_s
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ValueError(f"duration_s={duration_s!r} is not an integer multiple of dt_s={dt_s!r}")
    return np.arange(int(round(n))) * dt_s

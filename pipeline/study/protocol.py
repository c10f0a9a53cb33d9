"""Peterka's protocol as settings: which PRTS tilts a frequency analysis runs (analysis.protocol runs them).

A protocol is a set of conditions, each a PRTS of one length (242 states: Peterka 2002's 60.5 s cycle; 80
states: the 20 s cycle of the human reference data) at one peak-to-peak amplitude, run for a whole number
of cycles of which the first is discarded. Profiles carry one in their [analysis] section; this module
owns its ranges, so that a profile is refused on load, naming the key.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

#: the PRTS lengths analysis.stimulus generates (Peterka's two shift registers)
PRTS_STATES = (242, 80)
#: Peterka 2002's amplitudes, peak to peak (deg)
PETERKA_AMPLITUDES_DEG = (0.5, 1.0, 2.0, 4.0, 8.0)
#: the human reference data's amplitudes (deg p-p, 80-state PRTS; analysis/data)
HUMAN_AMPLITUDES_DEG = (0.5, 1.0)
#: the stimulus of the human reference data
HUMAN_PRTS_STATES = 80
#: Peterka 2002's stimulus (60.5 s cycle)
PETERKA_PRTS_STATES = 242
#: the largest peak-to-peak amplitude (deg): twice the joint limit
MAX_AMPLITUDE_DEG = 16.0


@dataclass(frozen=True)
class Condition:
    """One PRTS condition."""

    states: int
    amplitude_deg: float
    cycles: int

    @property
    def label(self) -> str:
        return f"prts{self.states}_{self.amplitude_deg:g}deg"


@dataclass(frozen=True)
class Protocol:
    """Peterka's protocol: PRTS conditions (length, amplitudes, cycles including the discarded first).

    Errors name the field first, so that a profile can name its key (``analysis.<field> ...``).
    """

    states: int = 242
    amplitudes_deg: tuple[float, ...] = PETERKA_AMPLITUDES_DEG
    cycles: int = 6
    human_amplitudes_deg: tuple[float, ...] = HUMAN_AMPLITUDES_DEG
    human_cycles: int = 6

    def __post_init__(self):
        if self.states not in PRTS_STATES or isinstance(self.states, bool):
            raise ValueError(f"states must be one of {list(PRTS_STATES)}, got {self.states!r}")
        for name in ("cycles", "human_cycles"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 2:
                raise ValueError(
                    f"{name} must be an integer >= 2 (one discarded, one analysed), got {value!r}"
                )
        for name in ("amplitudes_deg", "human_amplitudes_deg"):
            given = tuple(getattr(self, name))
            if not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in given):
                raise ValueError(f"{name} must be numbers (deg peak to peak), got {given}")
            values = tuple(float(a) for a in given)
            if len(set(values)) != len(values) or not all(0 < a <= MAX_AMPLITUDE_DEG for a in values):
                raise ValueError(
                    f"{name} must be distinct peak-to-peak amplitudes in (0, {MAX_AMPLITUDE_DEG:g}] deg,"
                    f" got {values}"
                )
            object.__setattr__(self, name, values)
        if not self.amplitudes_deg:
            raise ValueError("amplitudes_deg must hold at least one amplitude")

    def conditions(self) -> list[Condition]:
        """Every condition once, the amplitude series first, then the human comparison (80 states)."""
        out = [Condition(self.states, a, self.cycles) for a in self.amplitudes_deg]
        for a in self.human_amplitudes_deg:
            if all((c.states, c.amplitude_deg) != (HUMAN_PRTS_STATES, a) for c in out):
                out.append(Condition(HUMAN_PRTS_STATES, a, self.human_cycles))
        return out

    @classmethod
    def from_settings(cls, settings: dict) -> Protocol:
        """From a profile's [analysis] section (keys as the fields; tuples from lists)."""
        unknown = sorted(set(settings) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"unknown protocol setting(s) {unknown}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()})

    def replace(self, **changes) -> Protocol:
        return dataclasses.replace(self, **changes)

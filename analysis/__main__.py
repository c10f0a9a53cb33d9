"""``python -m analysis``: pre-/post-optimization analysis of the SNS closed loop.

    python -m analysis frequency [--params FILE.json] [--experiment fsa] [--amplitude-deg 1]
                                 [--freq 0.02 0.05 ...] --out DIR

Writes DIR/frequency_response.csv (freq_hz, then gain in dB and phase in degrees of each curve: the
empirical closed loop, the linearized closed loop and Peterka's model, with the empirical coherence),
DIR/peterka.json (the model's parameters, structure and provenance), DIR/linearization.json (operating
point, poles, loop margins), DIR/comparison.json (RMS gain and phase errors against Peterka per band) and
the Bode figure DIR/bode.{png,svg}.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DEFAULT_FMU = Path("build/fmu/BlockPerson.fmu")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m analysis", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("frequency", help="frequency response against Peterka's model")
    p.add_argument("--params", type=Path, help="free parameters (JSON), default: the FSA/Hilts design")
    p.add_argument("--experiment", default="fsa", help="experiment whose design and steps are used")
    p.add_argument("--amplitude-deg", type=float, default=1.0, help="platform amplitude of the sweep")
    p.add_argument("--freq", type=float, nargs="+", help="sweep frequencies, Hz")
    p.add_argument("--fmu", type=Path, default=DEFAULT_FMU)
    p.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        from .report_frequency import run_frequency

        summary = run_frequency(
            args.fmu, args.experiment, args.params, args.amplitude_deg, args.freq, args.out
        )
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary["comparison"]["empirical"].get("band (0.017-2.23 Hz)", {})))
    return 0


if __name__ == "__main__":
    sys.exit(main())

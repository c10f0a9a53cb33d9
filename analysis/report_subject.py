"""What the report's section "The SNS as a subject" shows: the fit to people's sway responses
(``python -m analysis fit-human``, analysis.humanfit) read from its folder, and the ablation (the same fit
with each option off, one folder each). Its out-of-sample checks (the profile's whole protocol on the
fitted subject) are the frequency section's "fitted to people" design."""

from __future__ import annotations

from pathlib import Path

from analysis.humanfit import OPTION_PARAMETERS
from analysis.subject import TONIC_LIMIT_PERCENT
from pipeline.run.files import read_json
from pipeline.study.balance import STUDY_PSO


def _read(path: Path) -> dict:
    return read_json(path, ValueError, "run python -m analysis fit-human first")


def _inside(fit: dict, key: str) -> list[str]:
    return [f"{c[key]}/{c['n_bands']}" for c in fit["conditions"].values()]


def ablation(fit: dict, without: dict[str, Path]) -> list[list[str]]:
    """One row per option: the fit without it, per condition inside +-1 SD (and +-2 SD), its cost, and the
    bands inside +-1 SD that the option buys (the full fit's count minus this one's, summed over the
    conditions)."""
    full = sum(c["both_inside_1sd"] for c in fit["conditions"].values())
    rows = [["all options", *_inside(fit, "both_inside_1sd"), *_inside(fit, "both_inside"),
             f"{fit['cost']:.4g}", "–"]]  # fmt: skip
    for option, folder in without.items():
        other = _read(folder / "fit.json")
        if option in other["options"]:
            raise ValueError(
                f"{folder / 'fit.json'} is not a fit without {option}: its options are {other['options']}"
            )
        bought = full - sum(c["both_inside_1sd"] for c in other["conditions"].values())
        rows.append([f"without {option.replace('_', ' ')}", *_inside(other, "both_inside_1sd"),
                     *_inside(other, "both_inside"), f"{other['cost']:.4g}", f"{bought:+d}"])  # fmt: skip
    return rows


def sinusoid_rows(sinusoid_dir: Path) -> list[list[str]]:
    """The fitted subject on the study's sinusoid (score-subject): the scorecard's rows 3 and 4."""
    scored = _read(sinusoid_dir / "sinusoid.json")
    return [
        [c["quote"], c["metric"], c["value"], "PASS" if c["passed"] else "FAIL"] for c in scored["claims"]
    ]


def context(fit_dir: Path, without: dict[str, Path], sinusoid_dir: Path, reading_values: dict) -> dict:
    """The fit's in-sample figures, its fitted values beside the reading's and the study's, the ablation
    (`without`: option -> the folder of the fit without it) and the subject on the study's sinusoid."""
    fit = _read(fit_dir / "fit.json")
    tonic = fit["subject"].get("quiet_tonic_percent_fmax", {})
    structure = {p.name: option for option, params in OPTION_PARAMETERS.items() for p in params}
    return {
        "options": [o.replace("_", " ") for o in fit["options"]],
        "ablation_header": [
            "fit",
            *(f"±{k} SD, {label}" for k in (1, 2) for label in fit["conditions"]),
            "cost",
            "bands bought",
        ],
        "ablation": ablation(fit, without),
        "sinusoid": sinusoid_rows(sinusoid_dir),
        "fit": fit,
        "conditions": [
            [
                label,
                f"{c['both_inside_1sd']}/{c['n_bands']}",
                f"{c['both_inside']}/{c['n_bands']}",
                f"{c['rms_log_gain_db']:.1f} dB",
                f"{c['rms_phase_deg']:.0f}°",
            ]
            for label, c in fit["conditions"].items()
        ],
        "tonic": ", ".join(f"{m.upper()} {v:.1f} %" for m, v in tonic.items()),
        "on_stop": ", ".join(
            f"{run} {100 * share:.0f} %" for run, share in fit["subject"]["on_stop_fraction"].items()
        ),
        "tonic_limit": TONIC_LIMIT_PERCENT,
        "unknowns": [
            [name, f"{value:.4g}", f"{reading_values[name]:.4g}" if name in reading_values else "–"]
            for name, value in fit["design_values"].items()
            if structure.get(name, "tonic_drive") == "tonic_drive"
        ],
        "structure": [
            [name, structure[name].replace("_", " "), f"{value:.4g}"]
            for name, value in fit["design_values"].items()
            if structure.get(name, "tonic_drive") != "tonic_drive"
        ],
        "tonic_currents": [
            [name, f"{value:.4g}", f"{STUDY_PSO[name]:.4g}"]
            for name, value in fit["free_parameters"].items()
            if name.endswith(".I_tonic")
        ],
    }


def results(fit_dir: Path, without: dict[str, Path], sinusoid_dir: Path) -> dict:
    """The fit's headline numbers, the ablation's table and the study's sinusoid for results.json."""
    fit = _read(fit_dir / "fit.json")
    return {
        "ablation": ablation(fit, without),
        "study_sinusoid": _read(sinusoid_dir / "sinusoid.json")["claims"],
        "cost": fit["cost"],
        "evaluations": fit["evaluations"],
        "conditions": fit["conditions"],
        "quiet_tonic_percent_fmax": fit["subject"].get("quiet_tonic_percent_fmax"),
        "on_stop_fraction": fit["subject"]["on_stop_fraction"],
        "options": fit["options"],
        "design_values": fit["design_values"],
    }

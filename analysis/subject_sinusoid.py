"""The fitted subject at the study's own task (``python -m analysis score-subject``): the study's sinusoidal
platform, never fitted to, scored by the replication scorecard's rows for a tuned design."""

from __future__ import annotations

from pathlib import Path

from analysis.subject import load_subject
from pipeline.run.rundir import OutputFolder, add_force_option, check_output_path
from pipeline.study.balance import build_balance_network
from pipeline.study.experiment import Experiment


def score_subject(fit_dir: Path, plant_fmu: Path, experiment: Experiment) -> dict:
    """The fitted subject at the study's own task, never fitted to it: the experiment's sinusoidal
    platform through the plant FMU, scored by the scorecard's rows for a tuned design (tracking and
    co-activation, pipeline.replication.scorecard)."""
    from pipeline.replication.run import score_design
    from pipeline.study.params import load_params

    subject, params = load_subject(fit_dir, experiment)
    free = load_params(params, build_balance_network(subject.balance_design()))
    claims = score_design(subject, plant_fmu, free)
    return {
        "experiment": subject.to_dict(),
        "claims": [c.to_dict() for c in claims],
        "passed": sum(c.passed for c in claims),
        "total": len(claims),
    }


def register(subparsers) -> None:
    s = subparsers.add_parser(
        "score-subject",
        help="the fitted subject on the study's sinusoid, scored by the scorecard (out of sample)",
        description=score_subject.__doc__,
    )
    s.add_argument("--profile", default="paper", help="the profile whose experiment (sinusoid) is run")
    s.add_argument("--subject", type=Path, required=True, metavar="FIT_DIR", help="a folder of fit-human")
    s.add_argument("--fmu", type=Path, help="the plant FMU with its own platform (default: the project's)")
    s.add_argument("--out", type=Path, required=True, help="output folder")
    add_force_option(s)
    s.set_defaults(func=run_score_subject)


def run_score_subject(args) -> int:
    from fmu.freshness import DEFAULT_PLANT_FMU, require_current_fmu
    from pipeline.cosim.runfiles import write_json
    from pipeline.run.provenance import record
    from pipeline.study.profile import load_profile

    check_output_path(args.out)
    fmu = args.fmu or DEFAULT_PLANT_FMU
    require_current_fmu(fmu)
    scored = score_subject(args.subject, fmu, load_profile(args.profile).base_experiment)
    with OutputFolder(args.out, "score-subject", force=args.force) as folder:
        write_json(folder.path / "sinusoid.json", scored | {"provenance": record({"fmu": fmu})})
    for c in scored["claims"]:
        print(f"{c['id']}: {'PASS' if c['passed'] else 'FAIL'} ({c['value']})")
    return 0

"""Command line of the FMU builder: `python -m fmu COMMAND`, COMMAND one of build, check, accuracy,
reference, crosscheck-opensim, sources."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# OpenSim itself is imported only when a case runs
from fmu.opensim_crosscheck import CASES as CROSSCHECK_CASES
from fmu.opensim_crosscheck import RESULT_JSON, RESULT_MD, check_duration
from fmu.paths import FORCE_FILE_HELP, build_dir, build_hint, check_new_file, default_fmu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="build an FMU from a Modelica class of the BalancePlant library")
    build.add_argument("--model", required=True, help="class name, short (BlockPerson) or full")
    build.add_argument("--out", type=Path, default=Path("build/fmu"), help="output directory")
    build.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    build.add_argument("--force", action="store_true", help="replace the model's FMU in --out if it exists")
    check = sub.add_parser("check", help="validate FMUs (fmpy validate) and report findings")
    check.add_argument("fmus", nargs="+", type=Path)
    accuracy = sub.add_parser("accuracy", help="measure co-simulation accuracy against the CVODES reference")
    accuracy.add_argument("fmu", type=Path, help="the BlockPerson FMU")
    accuracy.add_argument("--out", type=Path, default=Path("build/fmu/accuracy.json"))
    accuracy.add_argument("--force", action="store_true", help=FORCE_FILE_HELP)
    sub.add_parser("reference", help="regenerate the reference CSV shipped with the library (CVODES)")
    crosscheck = sub.add_parser(
        "crosscheck-opensim", help="compare the plant FMU with the plant built in OpenSim (docs/plant.md)"
    )
    crosscheck.add_argument(
        "--fmu", type=Path, default=default_fmu("BlockPerson"), help="the BlockPerson FMU"
    )
    crosscheck.add_argument(
        "--out",
        type=Path,
        default=build_dir() / "crosscheck-opensim",
        help="folder for crosscheck-opensim.json and crosscheck-opensim.md",
    )
    crosscheck.add_argument(
        "--case",
        action="append",
        choices=list(CROSSCHECK_CASES),
        help="a case to run (repeatable; default: all)",
    )
    crosscheck.add_argument(
        "--duration", type=float, help="simulated seconds of every case (default: each case's own duration)"
    )
    crosscheck.add_argument("--force", action="store_true", help="replace the results in --out if they exist")
    sources = sub.add_parser("sources", help="list the files an FMU is built from (the staleness digest's)")
    sources.add_argument(
        "--makefile", type=Path, help="write them as make's FMU_BUILDER_SOURCES to this file instead"
    )
    args = parser.parse_args(argv)
    try:
        if args.command == "build":
            check_new_file(args.out / f"{args.model.rsplit('.', 1)[-1]}.fmu", args.force)
        elif args.command == "accuracy":
            check_new_file(args.out, args.force)
        elif args.command == "crosscheck-opensim":
            if args.out.exists() and not args.out.is_dir():
                raise NotADirectoryError(f"--out {args.out} is a file; expected a folder")
            for name in (RESULT_JSON, RESULT_MD):
                check_new_file(args.out / name, args.force)
            if not args.fmu.is_file():
                raise FileNotFoundError(
                    f"--fmu {args.fmu} does not exist; build it with {build_hint('BlockPerson')}"
                )
            if args.duration is not None:
                check_duration(args.duration)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    if args.command == "build":
        from fmu.build import build_fmu

        start = time.perf_counter()
        built = build_fmu(args.model, args.out, fmi_version=args.fmi)
        print(
            f"built {built.path} ({built.model.source.class_name}, FMI {args.fmi}.0) in "
            f"{time.perf_counter() - start:.1f} s"
        )
        return 0
    if args.command == "accuracy":
        from fmu.accuracy import main as accuracy_main

        accuracy_main(args.fmu, args.out)
        return 0
    if args.command == "crosscheck-opensim":
        from fmu.opensim_crosscheck import main as crosscheck_main

        crosscheck_main(args.fmu, args.out, args.case or list(CROSSCHECK_CASES), args.duration)
        print(f"wrote {args.out}")
        return 0
    if args.command == "sources":
        return _sources(args.makefile)
    if args.command == "reference":
        from fmu.reference import regenerate_block_person_reference

        for path in regenerate_block_person_reference():
            print(f"wrote {path}")
        return 0
    from fmu.check import check_fmus

    return 0 if check_fmus(args.fmus) else 1


def _sources(makefile: Path | None) -> int:
    from fmu.freshness import source_files
    from fmu.sources import makefile as make_fragment

    files = [path for _, path in source_files()]
    if makefile is None:
        print("\n".join(map(str, files)))
        return 0
    # written whole and then renamed: make never includes a fragment cut short
    makefile.parent.mkdir(parents=True, exist_ok=True)
    partial = makefile.with_name(makefile.name + ".partial")
    partial.write_text(make_fragment("FMU_BUILDER_SOURCES", str(makefile), files))
    partial.replace(makefile)
    return 0


if __name__ == "__main__":
    sys.exit(main())

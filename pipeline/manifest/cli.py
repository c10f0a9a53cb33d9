"""``python -m pipeline step | status | makefile``: run the pipeline's steps from the manifest.

    python -m pipeline step fsa --profile quick [--build build]   # run one step, record its inputs' digest
    python -m pipeline step opt --profile quick --cluster local   # its work on Dask, if it takes --cluster
    python -m pipeline status --profile quick [--build build]     # which results are current, which stale
    python -m pipeline makefile --out build/pipeline/steps.mk      # the make rules of every step
    python -m pipeline makefile --controller --out build/fmu/controller.mk  # the controller FMU's sources

See :mod:`pipeline.manifest`. ``make pipeline`` uses all three.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from fmu.paths import FORCE_FILE_HELP, check_new_file
from pipeline.manifest import (
    BY_NAME,
    STEPS,
    Layout,
    ManifestError,
    controller_makefile,
    folder,
    makefile,
    status,
    step,
    write_record,
)
from pipeline.run.executors import add_cluster_option, check_executor_options
from pipeline.run.files import atomic_write_text


def _layout_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", required=True, help="the profile of the run (paper, quick, FILE.toml)")
    p.add_argument("--build", type=Path, default=Path("build"), help="the build directory (default: build)")


def register(subparsers) -> None:
    p = subparsers.add_parser("step", help="run one step of the pipeline and record the digest of its inputs")
    p.add_argument("name", choices=list(BY_NAME), help="the step")
    _layout_options(p)
    add_cluster_option(p, "the step's work, if its commands take --cluster,")
    p.set_defaults(func=_step)
    s = subparsers.add_parser("status", help="which results of a run are current, stale or missing")
    _layout_options(s)
    s.add_argument("--check", action="store_true", help="exit with status 1 if any result is not current")
    s.set_defaults(func=_status)
    m = subparsers.add_parser("makefile", help="write the make rules of the pipeline's steps")
    m.add_argument("--out", type=Path, required=True, help="the makefile to write")
    m.add_argument(
        "--controller",
        action="store_true",
        help="write the sources of the controller FMU and the SSP package (make's CONTROLLER_SOURCES)",
    )
    m.add_argument("--force", action="store_true", help=FORCE_FILE_HELP)
    m.set_defaults(func=_makefile)


def _step(args) -> int:
    check_executor_options(None, args.cluster)
    layout = Layout(args.build, args.profile)
    # the digest is taken before the step runs: an input edited while it runs leaves the result stale
    digest = layout.digest(args.name)
    if status(layout.run, args.name, layout.input_files(args.name))[0] == "current":
        # make reran it because a file's time changed (a touch, a checkout), not its content: the result
        # stands, and its files get today's time so that make agrees
        for name in step(args.name).files:
            os.utime(folder(layout.run, args.name) / name)
        print(f"step {args.name}: its inputs' contents are those it was made from; not rerun", flush=True)
        return 0
    started = time.time()
    for argv in layout.argv(args.name, args.cluster):
        print(" ".join(argv[1:]), flush=True)
        done = subprocess.run(argv)
        if done.returncode != 0:
            return done.returncode
    if not layout.target(args.name).is_file():
        raise ManifestError(f"step {args.name!r} finished without writing {layout.target(args.name)}")
    write_record(layout.run, args.name, digest)
    if layout.digest(args.name)["sha256"] != digest["sha256"]:
        # an input changed while the step ran: the result is of the old input, so its files take the time
        # the step started, older than the change, and make runs the step again
        for name in step(args.name).files:
            path = folder(layout.run, args.name) / name
            if path.is_file():
                os.utime(path, (started, started))
        why = status(layout.run, args.name, layout.input_files(args.name))[1]
        print(
            f"warning: an input of step {args.name} changed while it ran ({why}); its result is out of date "
            "and make will run it again",
            file=sys.stderr,
        )
    return 0


def _status(args) -> int:
    layout = Layout(args.build, args.profile)
    current = True
    for s in STEPS:
        state, why = status(layout.run, s.name, layout.input_files(s.name))
        current &= state == "current"
        print(f"{s.name:18} {state:10} {why}")
    return 0 if current or not args.check else 1


def _makefile(args) -> int:
    check_new_file(args.out, args.force)
    atomic_write_text(args.out, controller_makefile(args.out) if args.controller else makefile(args.out))
    print(f"wrote {args.out}", file=sys.stderr)
    return 0

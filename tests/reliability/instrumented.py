"""Run ``python -m pipeline ...`` with instruments for the reliability tests; not collected by pytest.

    python instrumented.py [--calls FILE] [--writes FILE --watch DIR] COMMAND ARGS...

--calls FILE: before every swarm evaluation, append ``<stage> <rows>`` to FILE (flushed, so that a killed
  run leaves a complete record of the evaluations it started). <stage> is the optimization stage being
  minimized, ``-`` outside a stage (the seed and result scores).
--writes FILE --watch DIR: record, through a Python audit hook, every file under DIR opened for writing and
  every rename into DIR; written to FILE as JSON lines when the command ends.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC


def _path(value) -> Path | None:
    if isinstance(value, bytes):
        value = os.fsdecode(value)
    if isinstance(value, (str, os.PathLike)):
        return Path(os.path.abspath(value))
    return None  # a file descriptor


def watch_writes(directory: Path, log: Path) -> None:
    """Audit hook: which files under `directory` are opened for writing, and which are renamed there."""
    directory = Path(os.path.abspath(directory))
    events: list[dict] = []

    def inside(path: Path | None) -> bool:
        return path is not None and (path == directory or directory in path.parents)

    def hook(event, args):
        if event == "open":
            path, mode, flags = _path(args[0]), args[1], args[2]
            writes = any(c in mode for c in "wax+") if isinstance(mode, str) else bool(flags & WRITE_FLAGS)
            if writes and inside(path):
                events.append({"event": "open", "path": str(path)})
        elif event == "os.rename":
            src, dst = _path(args[0]), _path(args[1])
            if inside(dst):
                events.append({"event": "rename", "src": str(src), "dst": str(dst)})

    sys.addaudithook(hook)

    def dump():
        log.write_text("".join(json.dumps(e) + "\n" for e in events))

    import atexit

    atexit.register(dump)


def count_evaluations(calls: Path) -> None:
    """Record every swarm evaluation with its stage, before it starts."""
    import pipeline.optimize.run as run
    from pipeline.optimize.swarm_evaluator import SwarmEvaluator

    stage = ["-"]
    evaluate = SwarmEvaluator.__call__

    def logged_evaluate(self, X):
        with open(calls, "a") as handle:
            handle.write(f"{stage[0]} {len(X)}\n")
            handle.flush()
            os.fsync(handle.fileno())
        return evaluate(self, X)

    def staged(minimize):
        def staged_minimize(*args, checkpoint, **kwargs):
            stage[0] = Path(checkpoint).stem.removeprefix("checkpoint_")
            try:
                return minimize(*args, checkpoint=checkpoint, **kwargs)
            finally:
                stage[0] = "-"

        return staged_minimize

    SwarmEvaluator.__call__ = logged_evaluate
    # every optimizer's stages (PSO, CMA-ES) run through the engine table
    run.ENGINES = {name: e._replace(minimize=staged(e.minimize)) for name, e in run.ENGINES.items()}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False)
    parser.add_argument("--calls", type=Path)
    parser.add_argument("--writes", type=Path)
    parser.add_argument("--watch", type=Path)
    options, command = parser.parse_known_args(argv)
    if options.writes:
        watch_writes(options.watch, options.writes)
    if options.calls:
        count_evaluations(options.calls)
    from pipeline.cli import main as pipeline_main

    return pipeline_main(command)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

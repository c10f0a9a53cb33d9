"""Command-line entry point: ``python -m pipeline <command> [options]``, or the command that installing the
package puts on the PATH (pyproject.toml's ``[project.scripts]``, :func:`script`), with the same commands.

Commands register themselves, so adding one never edits this file: every package inside ``pipeline`` (at
any depth) that has a module ``cli`` defining ``register(subparsers)`` is found at start-up.
``register`` adds its parser with ``subparsers.add_parser(...)`` and sets ``func`` (``args -> exit code``)
with ``set_defaults``. A command reports bad input by raising ``ValueError`` or ``OSError`` with a clear
message; :func:`main` prints it and exits with status 2 instead of showing a traceback. SIGINT and SIGTERM
stop a command cleanly (:mod:`pipeline.run.interrupt`): one line, and exit status 130 or 143.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import pkgutil
import sys
from pathlib import Path

import pipeline
from pipeline.run.interrupt import Interrupted, stop_on_signals


def command_modules() -> list:
    """The ``cli`` modules of pipeline's packages, at any depth (``pipeline.optimize.cli``,
    ``pipeline.export.ssp.cli``), that define ``register``, in name order."""
    found = []
    packages = (
        info.name
        for info in pkgutil.walk_packages(pipeline.__path__, prefix=f"{pipeline.__name__}.")
        if info.ispkg
    )
    for package in sorted(packages):
        name = f"{package}.cli"
        if importlib.util.find_spec(name) is None:
            continue
        module = importlib.import_module(name)
        if callable(getattr(module, "register", None)):
            found.append(module)
    return found


#: the name the usage shows when the commands run as a module
MODULE_PROG = "python -m pipeline"


def build_parser(prog: str = MODULE_PROG) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=pipeline.__doc__)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in command_modules():
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None, prog: str = MODULE_PROG) -> int:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    return run_command(args.func, args)


def script() -> int:
    """The installed command (pyproject.toml's ``[project.scripts]``): :func:`main` under the name it was run
    by, which its usage shows."""
    return main(prog=Path(sys.argv[0]).name)


class _MessageFormatter(logging.Formatter):
    """Log records as the commands' own lines: plain for information, "warning: ..." above."""

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        return text if record.levelno < logging.WARNING else f"{record.levelname.lower()}: {text}"


def _log_to_stderr() -> None:
    """The project's log records from INFO up, and other libraries' warnings, on stderr."""
    root = logging.getLogger()
    if not root.handlers:  # an embedding program's configuration is kept
        handler = logging.StreamHandler()
        handler.setFormatter(_MessageFormatter())
        root.addHandler(handler)
        logging.getLogger(pipeline.__name__).setLevel(logging.INFO)


def run_command(func, args) -> int:
    """``func(args)`` with the exit statuses every command shares: 2 for bad input (with its message),
    128 + N for signal N (SIGINT, SIGTERM; one line), else what ``func`` returns. The project's log
    records of level INFO and above go to stderr."""
    _log_to_stderr()
    try:
        with stop_on_signals():
            return int(func(args) or 0)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(exc.message, file=sys.stderr)
        return exc.exit_code

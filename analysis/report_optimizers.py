"""The report's optimizer section: the study's PSO against CMA-ES on equal budgets (docs/optimize.md).

It reads what `python -m pipeline compare-optimizers` wrote into RUN/optimizers/: comparison.json and the
figures convergence.png, costs.png and parameters.png.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from pipeline.comparison.run import TABLE_HEADER, table_rows
from pipeline.optimize.profile import OPTIMIZERS


class ComparisonMissing(ValueError):
    """The run directory lacks the comparison's outputs."""


def _read(run_dir: Path) -> dict:
    path = run_dir / "optimizers" / "comparison.json"
    if not path.is_file():
        raise ComparisonMissing(
            f"{path} is missing; run `make compare` (python -m pipeline compare-optimizers)"
        )
    return json.loads(path.read_text())


def _img(path: Path, alt: str) -> str:
    if not path.is_file():
        raise ComparisonMissing(f"{path} is missing; run python -m pipeline compare-optimizers first")
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def results(run_dir: Path) -> dict:
    """The comparison's headline numbers for results.json."""
    record = _read(run_dir)
    return {
        "verdict": record["verdict"],
        "budgets": {
            budget: {
                o: {
                    "cost_median": g[o]["cost"]["median"],
                    "cost_min": g[o]["cost"]["min"],
                    "seeds": g[o]["seeds"],
                }
                for o in OPTIMIZERS
                if o in g
            }
            | {"mann_whitney_p": g.get("mann_whitney_p")}
            for budget, g in record["summary"].items()
        },
    }


def section(run_dir: Path) -> str:
    """The HTML of the optimizer comparison."""
    record = _read(run_dir)
    header = TABLE_HEADER
    rows = [[html.escape(cell) for cell in row] for row in table_rows(record)]
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    folder = run_dir / "optimizers"
    cmaes = record["cmaes"]
    return "\n".join(
        [
            "<h2>Optimizers: the study's PSO against CMA-ES on equal budgets</h2>",
            "<p>Each run is the whole two-stage optimization from the Hilts seed with one optimizer and one "
            "seed, on the same search (tonic currents on a log scale, synapses in their band), evaluation "
            "backend and cost. CMA-ES (pycma, population "
            f"{cmaes['population'] or 'pycma default 4 + 3 ln n'}, initial step {cmaes['sigma']:g} of the "
            "bound widths, the seed as its first candidate) gets as many whole generations as fit in the "
            "PSO's evaluations. The costs are the search's (at the search steps).</p>",
            f"<p><b>{html.escape(record['verdict'])}</b> PSO stays the default: it is the study's.</p>",
            f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>",
            _img(folder / "convergence.png", "convergence of PSO and CMA-ES"),
            _img(folder / "costs.png", "final costs"),
            _img(folder / "parameters.png", "best parameters in their boxes"),
        ]
    )

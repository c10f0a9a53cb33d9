"""The pipeline's manifest: every step of the study, what it reads and what it writes, in one place.

A step is one command (``python -m pipeline simulate ...``, ``python -m analysis frequency ...``) that
writes one folder of a run directory (``build/pipeline/<profile>/``). Its inputs are

- **files**: the plant FMUs, the profile's TOML file and the results of the steps it follows, and
- **sources**: every project module its command imports, followed transitively through the imports of
  the fmu, pipeline and analysis packages (including imports inside functions), and the data files that
  ship beside those modules (experiment TOMLs, readings.toml, closed_loop.c, the human data), as the
  project's one sources authority computes them (pipeline.sources on fmu.sources). The built-in profiles
  are not among them: the profile a run uses is an input file.

The manifest also gives make the sources of the controller FMU (`controller_sources`); the plant FMUs'
come from fmu.sources itself, through ``python -m fmu sources``.

Three readers use this one description:

- ``make``: ``python -m pipeline makefile`` writes the rules (each target depends on its files and its
  sources, so editing ``pipeline/study/cost.py`` or an experiment TOML reruns what it feeds);
- ``python -m pipeline step NAME`` runs one step and records the digest of its inputs beside its results
  (``<folder>/inputs-NAME.json``), so that ``python -m pipeline status`` and the report can tell a current
  result from a stale one without make;
- the report and the end-to-end test, which find each step's folder and files here.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from fmu.sources import SourcesError
from fmu.sources import makefile as make_fragment
from pipeline.run.files import read_json
from pipeline.run.provenance import file_sha256
from pipeline.sources import GRAPH, PROJECT_ROOT, command_sources
from pipeline.study.balance import HUMAN_FIT_OPTIONS
from pipeline.study.profile import PROFILE_DIR

#: the plant FMUs: build/fmu/<model>.fmu
PLANT_MODEL = "BlockPerson"
DRIVEN_MODEL = "BlockPersonDrivenPlatform"


class ManifestError(ValueError):
    """A step, a layout or a record that the manifest does not know."""


@dataclass(frozen=True)
class Step:
    """One step of the pipeline.

    name: the step's name (``python -m pipeline step NAME``);
    folder: the folder it writes, relative to the run directory;
    target: the file, in ``folder``, whose presence means the step completed (make's target);
    module: the module run with ``python -m`` (``pipeline``, ``analysis`` or ``fmu``);
    commands: the argument lists, with ``{profile}``, ``{plant}``, ``{driven}``, ``{run}`` and ``{out}``
      (the folder) standing for the run's values, and ``{fmus}`` for both plant FMUs;
    entry: the modules that implement the commands (the start of the sources' import closure; the
      command line's dispatcher, ``<module>/__main__.py``, joins the sources by its own content only, as it
      imports each command's code when that command runs);
    fmus: the plant FMUs it reads (``plant``, ``driven``);
    profile: whether it reads the profile;
    after: the steps whose results it reads;
    products: the files it writes into its folder, beside ``target``;
    cluster: whether its commands take ``--cluster`` (docs/cluster.md): ``python -m pipeline step NAME
      --cluster ADDR`` (make's CLUSTER) passes it on to them. It is not one of the commands: where the work
      runs changes neither the results nor whether they are current.
    """

    name: str
    folder: str
    target: str
    module: str
    commands: tuple[tuple[str, ...], ...]
    entry: tuple[str, ...]
    fmus: tuple[str, ...] = ()
    profile: bool = True
    after: tuple[str, ...] = ()
    products: tuple[str, ...] = ()
    cluster: bool = False

    @property
    def files(self) -> tuple[str, ...]:
        """Every file the step leaves in its folder: the target and the products."""
        return (self.target, *self.products)


_RUN_FILES = ("trajectory.csv", "summary.json", "orientation.png", "tensions.svg")
_FREQUENCY_FILES = (
    "frf.csv",
    "protocol.json",
    "icfit.json",
    "human_comparison.json",
    "peterka.json",
    "linearization.json",
    "bode_human.svg",
    "bode_amplitudes.png",
)
_OPTIMIZE_FILES = ("history.csv", "best_params.json", "table1_tonic.md", "table2_synapses.csv")
_SIMULATE = ("simulate", "--profile", "{profile}", "--fmu", "{plant}", "--force", "--out", "{out}")
_FREQUENCY = ("frequency", "--profile", "{profile}", "--fmu", "{driven}", "--force", "--out", "{out}")
_OPTIMIZE = ("optimize", "--profile", "{profile}", "--fmu", "{plant}", "--resume", "--out", "{out}")
_SIMULATE_ENTRY = ("pipeline.cli", "pipeline.cosim.cli")
_FREQUENCY_ENTRY = ("analysis.frequency_step",)
_OPTIMIZE_ENTRY = ("pipeline.cli", "pipeline.optimize.cli")


def _simulation(name: str, *extra: str, after: tuple[str, ...] = ("check",)) -> Step:
    return Step(
        name, f"runs/{name}", "summary.json", "pipeline", ((*_SIMULATE, *extra),), _SIMULATE_ENTRY,
        fmus=("plant",), after=after, products=tuple(f for f in _RUN_FILES if f != "summary.json"),
    )  # fmt: skip


def _fit_human(name: str, *extra: str) -> Step:
    return Step(
        name, name, "fit.json", "analysis",
        (("fit-human", "--profile", "{profile}", "--fmu", "{driven}", *extra, "--force", "--out", "{out}"),),
        ("analysis.humanfit",), fmus=("driven",), after=("check",),
        products=("best_params.json", "fitted_subject.toml", "history.csv"), cluster=True,
    )  # fmt: skip


#: the ablation's fits: each option of the fit to people off in turn (step fit_human_without_<option>)
ABLATION_STEPS = {option: f"fit_human_without_{option}" for option in HUMAN_FIT_OPTIONS}


def _frequency(name: str, *extra: str, after: tuple[str, ...] = ("check",)) -> Step:
    return Step(
        name, name, "comparison.json", "analysis", ((*_FREQUENCY, *extra),), _FREQUENCY_ENTRY,
        fmus=("driven",), after=after, products=_FREQUENCY_FILES, cluster=True,
    )  # fmt: skip


#: the steps in an order in which they can run
STEPS: tuple[Step, ...] = (
    Step(
        "check", "check", "accuracy.json", "fmu",
        (("check", "{fmus}"), ("accuracy", "{plant}", "--force", "--out", "{out}/accuracy.json")),
        ("fmu.check", "fmu.accuracy"), fmus=("plant", "driven"), profile=False,
    ),
    _simulation("passive", "--controller", "passive"),
    _simulation("fsa"),
    _frequency("analysis_pre"),
    Step(
        "opt_tonic", "opt", "stage_tonic.json", "pipeline", ((*_OPTIMIZE, "--stage", "tonic"),),
        _OPTIMIZE_ENTRY, fmus=("plant",), after=("check",), cluster=True,
    ),
    Step(
        "opt", "opt", "result.json", "pipeline", ((*_OPTIMIZE, "--stage", "synapses"),), _OPTIMIZE_ENTRY,
        fmus=("plant",), after=("opt_tonic",), products=_OPTIMIZE_FILES, cluster=True,
    ),
    Step(
        "opt_coactivation", "opt_coactivation", "result.json", "pipeline",
        ((*_OPTIMIZE, "--cost", "coactivation"),), _OPTIMIZE_ENTRY, fmus=("plant",), after=("check",),
        products=_OPTIMIZE_FILES, cluster=True,
    ),
    _simulation("pso", "--params", "{run}/opt/best_params.json", after=("opt",)),
    _simulation("pso_coactivation", "--params", "{run}/opt_coactivation/best_params.json",
                after=("opt_coactivation",)),
    _frequency("analysis_post", "--params", "{run}/opt/best_params.json", after=("opt",)),
    _frequency("analysis_study", "--study-values", "pso"),
    # the SNS fitted to people's sway responses (80-state PRTS, 0.5 and 1 deg), then its out-of-sample
    # checks: the profile's whole protocol on the fitted subject
    _fit_human("fit_human"),
    *(_fit_human(name, "--without", option) for option, name in ABLATION_STEPS.items()),
    _frequency("analysis_fitted", "--subject", "{run}/fit_human", after=("fit_human",)),
    Step(
        "sinusoid_fitted", "sinusoid_fitted", "sinusoid.json", "analysis",
        (("score-subject", "--profile", "{profile}", "--subject", "{run}/fit_human", "--fmu", "{plant}",
          "--force", "--out", "{out}"),),
        ("analysis.subject_sinusoid",), fmus=("plant",), after=("fit_human",),
    ),
    Step(
        "replication", "replication", "scorecard.json", "pipeline",
        (("replicate", "--profile", "{profile}", "--fmu", "{plant}", "--opt", "{run}/opt",
          "--more-seeds", "{run}/seeds", "--force", "--out", "{out}"),),
        ("pipeline.cli", "pipeline.replication.cli"), fmus=("plant",), after=("opt",),
        products=("scorecard.md",), cluster=True,
    ),
    # PSO against CMA-ES over the profile's [comparison] seeds and budgets; the replication's PSO runs at the
    # full budget are the same runs and are reused
    Step(
        "optimizers", "optimizers", "comparison.json", "pipeline",
        (("compare-optimizers", "--profile", "{profile}", "--fmu", "{plant}", "--reuse", "{run}/opt",
          "{run}/seeds", "--resume", "--out", "{out}"),),
        ("pipeline.cli", "pipeline.comparison.cli"), fmus=("plant",), after=("replication",),
        products=("comparison.md", "convergence.png", "costs.png", "parameters.png"), cluster=True,
    ),
    Step(
        "screening", "screening", "sensitivity.json", "pipeline",
        (("screen", "--profile", "{profile}", "--fmu", "{plant}", "--force", "--out", "{out}"),),
        ("pipeline.cli", "pipeline.replication.cli"), fmus=("plant",), after=("check",),
        products=("sensitivity.md",), cluster=True,
    ),
    Step(
        "network", ".", "network.svg", "pipeline",
        (("network", "--diagram", "{out}/network.svg", "--force"),),
        ("pipeline.cli", "pipeline.study.cli"), profile=False,
    ),
    Step(
        "report", "report", "index.html", "analysis",
        (("report", "--run-dir", "{run}", "--out", "{out}", "--results", "{run}/results.json",
          "--force"),),
        ("analysis.report",), profile=False,
        after=("passive", "fsa", "analysis_pre", "pso", "pso_coactivation", "analysis_post",
               "analysis_study", "fit_human", *ABLATION_STEPS.values(), "analysis_fitted", "sinusoid_fitted",
               "network",
               "replication", "optimizers", "screening"),
    ),
)  # fmt: skip
BY_NAME = {s.name: s for s in STEPS}


def step(name: str) -> Step:
    try:
        return BY_NAME[name]
    except KeyError:
        raise ManifestError(f"no pipeline step {name!r}; the steps are {', '.join(BY_NAME)}") from None


def folder(run: Path, name: str) -> Path:
    """The folder a step writes in a run directory."""
    return Path(run) / step(name).folder


def target(run: Path, name: str) -> Path:
    """The file whose presence means the step completed."""
    return folder(run, name) / step(name).target


def record_path(run: Path, name: str) -> Path:
    """Where a step's record of its inputs lies, beside its results."""
    return folder(run, name) / f"inputs-{name}.json"


@dataclass(frozen=True)
class Layout:
    """Where a run of a profile lives under a build directory, as the Makefile lays it out."""

    build: Path
    profile: str  # a built-in profile's name or a profile TOML file

    @property
    def run(self) -> Path:
        return self.build / "pipeline" / self.profile.lstrip("/")  # as the Makefile's RUN

    @property
    def profile_file(self) -> Path:
        builtin = PROFILE_DIR / f"{self.profile}.toml"
        return builtin if builtin.is_file() else Path(self.profile)

    def fmu(self, which: str) -> Path:
        return self.build / "fmu" / f"{PLANT_MODEL if which == 'plant' else DRIVEN_MODEL}.fmu"

    def folder(self, name: str) -> Path:
        return folder(self.run, name)

    def target(self, name: str) -> Path:
        return target(self.run, name)

    def digest(self, name: str) -> dict:
        return inputs_digest(name, self.input_files(name))

    def input_files(self, name: str) -> dict[str, Path]:
        """The step's input files by role: fmu:<which>, profile, and every file of the steps it follows
        (their targets as step:<name>, their products as step:<name>/<file>: a step may read any of them,
        as pso reads opt's best_params.json)."""
        s = step(name)
        files = {f"fmu:{which}": self.fmu(which) for which in s.fmus}
        if s.profile:
            files["profile"] = self.profile_file
        for before in s.after:
            files[f"step:{before}"] = self.target(before)
            files.update({f"step:{before}/{p}": folder(self.run, before) / p for p in step(before).products})
        return files

    def argv(self, name: str, cluster: str | None = None) -> list[list[str]]:
        """The step's commands, each a full argument list for this interpreter; with `cluster`, those of a
        step that takes it run their work there (``--cluster``)."""
        s = step(name)
        values = {
            "profile": self.profile,
            "plant": str(self.fmu("plant")),
            "driven": str(self.fmu("driven")),
            "run": str(self.run),
            "out": str(self.folder(name)),
        }
        commands = []
        for command in s.commands:
            args = []
            for arg in command:
                if arg == "{fmus}":
                    args += [values["plant"], values["driven"]]
                else:
                    args.append(arg.format(**values))
            if cluster is not None and s.cluster:
                args += ["--cluster", cluster]
            commands.append([sys.executable, "-m", s.module, *args])
        return commands


# ---- sources: the import closure of a step's entry modules (pipeline.sources) ----------------------

#: the controller FMU's and the SSP package's command module (build-controller, export-ssp, both in
#: pipeline.export.ssp.cli): make's CONTROLLER_SOURCES are its sources
EXPORT_ENTRY = ("pipeline.cli", "pipeline.export.ssp.cli")


def module_closure(entry: tuple[str, ...]) -> list[Path]:
    """The source files of the entry modules and of every project module they import, transitively
    (a module's packages' __init__ files included: importing a module runs them)."""
    try:
        return GRAPH.closure(entry)
    except SourcesError as exc:
        raise ManifestError(f"the manifest names a module that does not exist: {exc}") from None


@cache
def sources(name: str) -> tuple[Path, ...]:
    """The source and data files whose contents can change the step's results."""
    s = step(name)
    module_closure(s.entry)  # a misnamed entry is the manifest's error
    return command_sources(s.module, s.entry)


def controller_sources() -> tuple[Path, ...]:
    """The sources of the controller FMU (and the SSP package) beyond the plant FMU it is built from."""
    return command_sources("pipeline", EXPORT_ENTRY)


# ---- digests and records ------------------------------------------------------------------------------


def inputs_digest(name: str, files: dict[str, Path]) -> dict:
    """The digest of a step's inputs: its commands, its input files (by role, e.g. "fmu:plant", with their
    paths) and its sources (by path inside the project), each hashed by content, and one sha256 over the
    commands and the contents (not the files' paths: a moved build directory stays current)."""
    missing = [str(p) for p in files.values() if not Path(p).is_file()]
    if missing:
        raise ManifestError(f"step {name!r} needs {', '.join(missing)}, which do not exist")
    hashed = {
        role: {"path": str(Path(p).resolve()), "sha256": file_sha256(Path(p))} for role, p in files.items()
    }
    code = {str(p.relative_to(PROJECT_ROOT)): file_sha256(p) for p in sources(name)}
    contents = {role: f["sha256"] for role, f in hashed.items()}
    total = hashlib.sha256(json.dumps([step(name).commands, contents, code], sort_keys=True).encode())
    return {"step": name, "sha256": total.hexdigest(), "files": hashed, "sources": code}


def write_record(run: Path, name: str, digest: dict) -> Path:
    from pipeline.run.files import atomic_write_text

    path = record_path(run, name)
    atomic_write_text(path, json.dumps(digest, indent=1, sort_keys=True) + "\n")
    return path


def status(run: Path, name: str, files: dict[str, Path] | None = None) -> tuple[str, str]:
    """(state, why) of a step's result in a run directory: "current" (its recorded inputs are today's),
    "stale", "missing" (no result) or "unrecorded" (a result not made by ``python -m pipeline step``).

    files: the step's input files where they are now (Layout.input_files: in a copied build directory,
    the copy's FMUs and results, not the original's); by default the paths its record names."""
    if not target(run, name).is_file():
        return "missing", f"{target(run, name)} does not exist"
    gone = [folder(run, name) / p for p in step(name).products if not (folder(run, name) / p).is_file()]
    if gone:
        return "missing", f"{', '.join(map(str, gone))} {'does' if len(gone) == 1 else 'do'} not exist"
    path = record_path(run, name)
    if not path.is_file():
        return "unrecorded", f"{path} does not exist (not made by `python -m pipeline step`)"
    try:
        recorded = read_json(path, ManifestError)
        if files is None:
            files = {role: Path(f["path"]) for role, f in recorded["files"].items()}
        now = inputs_digest(name, files)
    except ManifestError as exc:
        return "stale", str(exc)
    except (KeyError, TypeError, AttributeError) as exc:  # valid JSON, but not a record this tool wrote
        return "stale", f"{path} is not a record of this tool's ({exc!r}): edited or damaged"
    if recorded["sha256"] == now["sha256"]:
        return "current", "its inputs are those it was made from"
    changed = [
        f"input {role}"
        for role in now["files"]
        if recorded["files"].get(role, {}).get("sha256") != now["files"][role]["sha256"]
    ]
    changed += [
        f"source {key}"
        for key in sorted(set(recorded["sources"]) | set(now["sources"]))
        if recorded["sources"].get(key) != now["sources"].get(key)
    ]
    return "stale", "changed: " + (", ".join(changed) if changed else "its commands")


# ---- make ---------------------------------------------------------------------------------------------


#: the command that writes the make rules: the rules change with its code too
GENERATOR_ENTRY = ("pipeline.cli", "pipeline.manifest.cli")


def makefile(out: Path) -> str:
    """Make rules for every step, in terms of the Makefile's BUILD, RUN, PROFILE, PROFILE_FILE, PLANT,
    DRIVEN, PY and CLUSTER_OPTION (``--cluster $(CLUSTER)``, or nothing); STEP_<name> names each step's
    target. The rules remake `out` (their own file) when a
    source of any step, or of the command that writes them, changes."""
    fmu_vars = {"plant": "$(PLANT)", "driven": "$(DRIVEN)"}

    def target(name: str) -> str:
        s = step(name)
        folder = "" if s.folder == "." else f"/{s.folder}"
        return f"$(RUN){folder}/{s.target}"

    lines = [
        "# Written by `python -m pipeline makefile` from pipeline/manifest; do not edit.",
        "",
    ]

    def outputs(name: str) -> list[str]:
        return [target(name)] + [str(Path(target(name)).parent / p) for p in step(name).products]

    for s in STEPS:
        # the target and the products are made together (a grouped target), and a later step needs them
        # all: a deleted product reruns its step
        prerequisites = [fmu_vars[f] for f in s.fmus]
        prerequisites += ["$(PROFILE_FILE)"] if s.profile else []
        prerequisites += [f for before in s.after for f in outputs(before)]
        prerequisites += [str(p.relative_to(PROJECT_ROOT)) for p in sources(s.name)]
        lines += [
            f"STEP_{s.name} := {target(s.name)}",
            " ".join(outputs(s.name)) + (" &: " if s.products else ": ") + " \\\n\t\t".join(prerequisites),
            f"\t$(PY) -m pipeline step {s.name} --profile $(PROFILE) --build $(BUILD) $(CLUSTER_OPTION)",
            "",
        ]
    everything = {p for s in STEPS for p in sources(s.name)}
    everything |= set(command_sources("pipeline", GENERATOR_ENTRY))
    return "\n".join(lines) + "\n" + make_fragment("STEPS_MK_SOURCES", str(out), everything, PROJECT_ROOT)


def controller_makefile(out: Path) -> str:
    """make's CONTROLLER_SOURCES (controller_sources), remaking `out` when one of them changes."""
    return make_fragment("CONTROLLER_SOURCES", str(out), controller_sources(), PROJECT_ROOT)

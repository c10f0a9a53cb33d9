"""``python -m analysis bench``: time the evaluation paths and the optimization, write results.json.

Measured in one run on this machine (ratios against the naive loop are the headline; absolute times move
with the machine's load):

- naive: fmpy's high-level FMU2Slave calls each step and the SNS stepped for one set at a time (numpy);
- fmu: the product's Python master (preallocated ctypes buffers, batched SNS), P = 1 and 20;
- compiled: the master's loop in C over the same FMU instances (pipeline.cosim.compiled), P = 1..80, and
  with the passive controller (the FMU's step alone);
- the physical limit: the same closed loop's arithmetic in one tight C loop with no FMI layer
  (analysis/bench_floor.py): the bare integration formula, and the FMU's integrator without FMI;
- the search steps' and tolerance's accuracy: 60 s trials against a reference at 0.25 ms / 0.05 ms
  (analysis/bench_accuracy.py);
- the reset: what starting a batch of runs (resetting and initializing the FMU instances, the SNS's
  steady state) costs against the batch;
- workers: a swarm evaluated on 1 and 2 worker processes, and what two busy cores cost each other (the
  most two workers can gain);
- Dask: the per-epoch overhead of a local Dask cluster (pipeline.run.cluster) against the local
  pool with as many worker processes, on the paper's swarm with 2 s and 60 s trials (median of 9
  alternating epochs);
- Peterka's protocol (analysis.protocol) on the FSA design through the driven-platform plant: the paper
  profile's PRTS conditions (five amplitudes x 6 cycles x 60.5 s and the 80-state human conditions) on the
  compiled path, co-simulation and analysis timed apart;
- the paper-scale PSO: projected from timed epochs and, with --full, measured end to end, once with every
  epoch (the study's protocol) and once with --stop-when converged;
- the study through two FMUs: a 60 s trial of the plant and SNS controller FMUs from the SSP package,
  stepped by fmpy's SSP master and by our master's two-FMU mode, against the Python master
  (pipeline.export.ssp);
- peak memory: of each product command run on its own (an optimization, Peterka's protocol), and of this
  process, which holds all of the above at once.

Short trials are timed and scaled to 60 s (the cost per step does not depend on the trial length). The
single-process paths are timed in CPU time (the best of three runs), which the other jobs of a shared
machine disturb far less than wall time; "x naive" compares CPU time per simulated second. Wall times are
recorded beside. Worker and PSO timings are wall times. results.json ends with the goals of
docs/performance.md, each with its measured value.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from analysis.bench_accuracy import step_accuracy
from analysis.bench_floor import VARIANTS, floor_seconds
from analysis.bench_summary import goals, summary_lines
from fmu.freshness import DEFAULT_DRIVEN_FMU, DEFAULT_PLANT_FMU, plant_fmu_help
from fmu.paths import FORCE_FILE_HELP, check_new_file
from pipeline.cosim.runfiles import write_json

NAIVE = "naive (fmpy high-level, unbatched SNS)"


def search_steps() -> dict[str, float]:
    """The paper profile's search steps and FMU tolerance (the profile owns them)."""
    from pipeline.study.profile import load_profile

    sim = load_profile("paper").experiment.simulation
    return {k: getattr(sim, k) for k in ("communication_step_ms", "sns_step_ms", "fmu_tolerance")}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bench",
        help="benchmark the evaluation paths and the optimization",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--fmu", type=Path, default=DEFAULT_PLANT_FMU, help=plant_fmu_help())
    p.add_argument(
        "--driven-fmu",
        type=Path,
        default=DEFAULT_DRIVEN_FMU,
        help="the driven-platform plant, for Peterka's protocol",
    )
    p.add_argument("--out", type=Path, default=Path("build/bench/results.json"))
    p.add_argument("--force", action="store_true", help=FORCE_FILE_HELP)
    p.add_argument("--full", action="store_true", help="also run the full paper-scale PSO once")
    p.set_defaults(func=run)


def _experiment(duration_s: float, **steps):
    from pipeline.study.experiment import load_experiment, shortened

    return shortened(load_experiment("fsa"), duration_s, **steps)


def naive_loop(fmu_path: Path, duration_s: float) -> tuple[float, float]:
    """(wall, CPU) seconds per simulated second: fmpy high-level calls by name each step, unbatched numpy
    SNS."""
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    from pipeline.cosim.master import ClosedLoop

    x = _experiment(duration_s)
    with ClosedLoop(fmu_path, x, 1) as loop:  # for the network and the design only
        net, design = loop.network, loop.design
        md = read_model_description(str(fmu_path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=loop.fmu._dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="naive",
        )
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        params = net.parameters(None)
        h = x.simulation.communication_step_s
        n_sub = x.simulation.sns_substeps
        dt = x.simulation.communication_step_ms / n_sub
        outs = ["ankle_angle", "tension_cw", "tension_ccw"]
        y = slave.getReal([vr[n] for n in outs])
        V = net.initial_state(params)
        start, cpu = time.perf_counter(), time.process_time()
        for k in range(round(duration_s / h)):
            motor = net.outputs(V)
            slave.setReal(
                [vr["motor_v_cw"], vr["motor_v_ccw"]],
                [float(motor["motor_cw"][0]), float(motor["motor_ccw"][0])],
            )
            slave.doStep(k * h, h)
            currents = design.input_currents(math.degrees(y[0]), y[1], y[2])
            for _ in range(n_sub):
                V = net.step(V, currents, params, dt=dt)
            y = slave.getReal([vr[n] for n in outs])
        elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
        slave.terminate()
        slave.freeInstance()
    return elapsed / duration_s, cpu / duration_s


def loop_seconds(
    loop_class,
    fmu_path: Path,
    n_sets: int,
    duration_s: float,
    controller: str = "sns",
    repeats: int = 3,
    **steps,
) -> tuple[float, float]:
    """(wall, CPU) seconds of one batch of n_sets trials per simulated second, the best of `repeats`."""
    import dataclasses

    x = dataclasses.replace(_experiment(duration_s, **steps), controller=controller)
    with loop_class(fmu_path, x, n_sets) as loop:
        free = np.tile(loop.network.spec.free_parameter_defaults(), (n_sets, 1))
        loop.run(free)  # warm-up: compilation caches, page faults
        wall = cpu = math.inf
        for _ in range(repeats):
            start, cpu_start = time.perf_counter(), time.process_time()
            loop.run(free)
            wall = min(wall, time.perf_counter() - start)
            cpu = min(cpu, time.process_time() - cpu_start)
        return wall / duration_s, cpu / duration_s


def reset_cost(fmu_path: Path, n_sets: int, **steps) -> dict:
    """CPU time of starting a batch (FMU instances reset and initialized, the SNS's steady state) against a
    60 s batch, at the search steps: what the persistent workers pay per epoch besides the simulation."""
    from pipeline.cosim.compiled import CompiledClosedLoop

    x = _experiment(60.0, **steps)
    with CompiledClosedLoop(fmu_path, x, n_sets) as loop:
        free = np.tile(loop.network.spec.free_parameter_defaults(), (n_sets, 1))
        loop.run(free)
        start = time.process_time()
        for _ in range(20):
            loop.start_run(free)
        start_s = (time.process_time() - start) / 20
        start = time.process_time()
        loop.run(free)
        batch_s = time.process_time() - start
    return {"batch": n_sets, "start_cpu_s": start_s, "batch_cpu_s": batch_s, "share": start_s / batch_s}


def _swarm(fmu_path: Path, x, n_particles: int) -> np.ndarray:
    from pipeline.cosim.master import ClosedLoop

    with ClosedLoop(fmu_path, x, 1) as probe:
        seed = probe.network.spec.free_parameter_defaults()
    return seed * (1 + 0.1 * np.random.default_rng(0).uniform(-1, 1, (n_particles, seed.size)))


def _epoch_seconds(evaluator, X) -> float:
    start = time.perf_counter()
    evaluator(X)
    return time.perf_counter() - start


def swarm_seconds(
    fmu_path: Path, workers: int, n_particles: int, duration_s: float, backend: str, repeats: int = 1, **steps
) -> float:
    """Wall time of one epoch of the swarm (the fastest of `repeats`, after a warm-up epoch)."""
    from pipeline.optimize.swarm_evaluator import SwarmEvaluator

    x = _experiment(duration_s, **steps)
    X = _swarm(fmu_path, x, n_particles)
    with SwarmEvaluator(fmu_path, x, workers, backend) as evaluator:
        evaluator(X)  # warm-up (worker start-up, compilation)
        return min(_epoch_seconds(evaluator, X) for _ in range(repeats))


def dask_overhead(fmu_path: Path, workers: int, n_particles: int, duration_s: float, repeats: int, **steps):
    """Per-epoch wall time of the same swarm on the local pool and on a local Dask cluster of as many
    worker processes, epochs alternating between the two (so that the machine's load hits both alike)."""
    from pipeline.optimize.swarm_evaluator import SwarmEvaluator

    x = _experiment(duration_s, **steps)
    X = _swarm(fmu_path, x, n_particles)
    with (
        SwarmEvaluator(fmu_path, x, workers, "compiled") as pool,
        SwarmEvaluator(fmu_path, x, workers, "compiled", cluster="local") as dask,
    ):
        pool(X), dask(X)  # warm-up (worker start-up, compilation)
        pairs = [(_epoch_seconds(pool, X), _epoch_seconds(dask, X)) for _ in range(repeats)]
    pool_s, dask_s = np.median(pairs, axis=0)
    overhead = float(np.median([d - p for p, d in pairs]))
    return {
        "trial_s": duration_s,
        "pool_epoch_s": float(pool_s),
        "dask_epoch_s": float(dask_s),
        "overhead_per_epoch_s": overhead,
        "overhead_percent": 100.0 * overhead / float(pool_s),
    }


def prts_protocol(driven_fmu: Path) -> dict:
    """Wall time of the paper profile's Peterka protocol on the FSA design (the analysis layer, run as the
    pipeline runs it), with the co-simulations' share and the time they simulate."""
    from analysis.protocol import run_protocol
    from pipeline.cosim.master import ClosedLoop
    from pipeline.study.profile import load_profile

    profile = load_profile("paper")
    protocol = profile.protocol
    with ClosedLoop(driven_fmu, profile.base_experiment) as loop:
        free = loop.network.spec.free_parameter_defaults()
    result = run_protocol(driven_fmu, profile.base_experiment, free, protocol)
    return {
        "conditions": [c.condition.label for c in result.conditions],
        "simulated_s": result.simulated_s,
        "simulation_wall_s": result.simulation_wall_time_s,
        "simulated_s_per_wall_s": result.simulated_s / result.simulation_wall_time_s,
        "protocol_wall_s": result.wall_time_s,
        "communication_step_ms": profile.base_experiment.simulation.communication_step_ms,
    }


def replication_times(fmu_path: Path, profile, full: bool, results: dict) -> dict:
    """The replication's full-size work on 2 workers: the screening (Morris and Sobol' points of the
    profile's sizes), projected from a timed sample of reading points and, with --full, measured; and the
    multi-seed PSO, which is `seeds` independent paper-size optimizations."""
    from pipeline.replication import screening
    from pipeline.replication.evaluate import PointEvaluator
    from pipeline.replication.search import space_filling
    from pipeline.study.readings import UNKNOWNS

    sizes = profile.replication
    k_all = len(UNKNOWNS)
    points = sizes["morris_trajectories"] * (k_all + 1) + sizes["sobol_samples"] * (
        sizes["sobol_factors"] + 2
    )
    sample = 24
    with PointEvaluator(fmu_path, profile.experiment, 2) as evaluate:
        space_filling(evaluate, 2, seed=8)  # start and warm the workers before timing
        start = time.perf_counter()
        space_filling(evaluate, sample, seed=7)
        per_point = (time.perf_counter() - start) / sample
        out = {
            "workers": 2,
            "sample_points": sample,
            "s_per_point": per_point,
            "screening_points": points,
            "screening_projected_s": per_point * points,
        }
        if full:
            start = time.perf_counter()
            morris = screening.morris(evaluate, sizes["morris_trajectories"], 1)
            factors = screening.continuous(screening.ranked(morris))[: sizes["sobol_factors"]]
            base = screening.reading_point(profile.experiment, fmu_path)
            screening.sobol(evaluate, factors, base, sizes["sobol_samples"], 1)
            out["screening_measured_s"] = time.perf_counter() - start
    single = results.get("paper_pso_measured", {}).get("wall_s")
    basis = "measured single paper PSO" if single else "projected single paper PSO"
    single = single or results["paper_pso_projection"]["projected_wall_s"]
    return out | {
        "seeds": sizes["seeds"],
        "multi_seed_pso_s": sizes["seeds"] * single,
        "multi_seed_pso_basis": f"{sizes['seeds']} x {basis}",
    }


def peak_memory_mib() -> dict[str, float]:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {"self_MiB": own, "largest_child_MiB": children}


#: runs `python -m MODULE ARGS...` and writes, as it ends, the peak resident set of its own process and
#: the largest of its workers' (KiB). Measured from inside: a child of the bench process would inherit the
#: bench's peak through fork and exec (Linux keeps ru_maxrss across execve); the command's own /proc VmHWM
#: does not, and its workers inherit at most the command's size when it started them.
_PEAK_LAUNCHER = """
import json, resource, runpy, sys
report, sys.argv = sys.argv[1], sys.argv[2:]
try:
    runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
finally:
    own = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
    workers = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    with open(report, "w") as out:
        json.dump({"own_KiB": own, "largest_worker_KiB": workers}, out)
"""


def command_peak_memory(commands: dict[str, list[str]], scratch: Path) -> dict[str, dict]:
    """Each command (`python -m MODULE ARGS...` as [MODULE, ARGS...]) run on its own: the peak resident set
    of its largest process (the command or one of its workers) and its wall time."""
    out = {}
    for name, argv in commands.items():
        log, report = scratch / f"{name}.stderr", scratch / f"{name}.memory.json"
        start = time.perf_counter()
        with log.open("w") as err:
            code = subprocess.call(
                [sys.executable, "-c", _PEAK_LAUNCHER, str(report), *argv],
                stdout=subprocess.DEVNULL,
                stderr=err,
            )
        if code != 0:
            raise RuntimeError(
                f"python -m {' '.join(argv)} exited with status {code}:\n{log.read_text()[-4000:]}"
            )
        peak = json.loads(report.read_text())
        out[name] = {
            "command": " ".join(["python -m", *argv]),
            "own_peak_MiB": peak["own_KiB"] / 1024.0,
            "largest_worker_peak_MiB": peak["largest_worker_KiB"] / 1024.0,
            "peak_MiB": max(peak.values()) / 1024.0,
            "wall_s": time.perf_counter() - start,
        }
    return out


def _batch_cpu_seconds(fmu_path: str, experiment, X: np.ndarray) -> float:
    """CPU seconds of one batch on the compiled path, in a worker process (its loops kept between calls)."""
    from pipeline.optimize.swarm_evaluator import evaluate_chunk

    start = time.process_time()
    evaluate_chunk(fmu_path, experiment, X, "compiled")
    return time.process_time() - start


def parallel_ceiling(fmu_path: Path, n_particles: int, duration_s: float, repeats: int = 9, **steps) -> dict:
    """How much two busy cores slow each other down: one worker's half of the swarm's epoch, in CPU seconds,
    alone and while the other worker runs the same batch, in `repeats` alternating pairs after a warm-up
    (medians: single timings of this size scatter by +/- 10 % here). Twice their ratio is the most two
    workers can gain over one on this machine, with perfect balance and nothing dispatched."""
    from pipeline.run.workers import WorkerPool

    x = _experiment(duration_s, **steps)
    job = (str(fmu_path), x, _swarm(fmu_path, x, n_particles // 2))
    pool = WorkerPool(2)
    try:
        pool.map(_batch_cpu_seconds, [job, job])  # warm-up: start-up, compilation, the kept loops
        pairs = [
            (pool.map(_batch_cpu_seconds, [job])[0], max(pool.map(_batch_cpu_seconds, [job, job])))
            for _ in range(repeats)
        ]
    finally:
        pool.close()
    alone, together = (float(v) for v in np.median(pairs, axis=0))
    return {
        "batch": n_particles // 2,
        "trial_s": duration_s,
        "alone_cpu_s": alone,
        "together_cpu_s": together,
        "slowdown": together / alone,
        "ceiling_speedup": 2.0 * alone / together,
    }


@dataclass
class Bench:
    """What the measurements share: the command's arguments, the FMUs, the results so far."""

    args: argparse.Namespace
    trial: float = 60.0
    results: dict = field(default_factory=dict)

    @property
    def fmu(self) -> Path:
        return self.args.fmu

    @cached_property
    def search(self) -> dict[str, float]:
        return search_steps()

    @property
    def search_label(self) -> str:
        return (
            f"search steps ({self.search['communication_step_ms']:g} ms/{self.search['sns_step_ms']:g} ms, "
            f"tolerance {self.search['fmu_tolerance']:g})"
        )

    @cached_property
    def profile(self):
        from pipeline.study.profile import load_profile

        return load_profile("paper")


def _timing(seconds, n_sets: int, steps_ms: float, trial: float) -> dict:
    """One row of the timings: a path's (wall, CPU) seconds per simulated second, on a batch of n_sets."""
    wall, cpu = seconds
    return {
        "batch": n_sets,
        "communication_step_ms": steps_ms,
        "batch_cpu_s_per_60s_trial": cpu * trial,
        "batch_wall_s_per_60s_trial": wall * trial,
        "trials_per_cpu_s": n_sets / (cpu * trial),
        "cpu_us_per_step_per_set": cpu / (1000.0 / steps_ms) / n_sets * 1e6,
        "wall_us_per_step_per_set": wall / (1000.0 / steps_ms) / n_sets * 1e6,
        "cpu_us_per_simulated_ms_per_set": cpu / 1000.0 / n_sets * 1e6,
    }


def measure_timings(bench: Bench) -> dict:
    """The evaluation paths: naive, the Python master, compiled, the physical limit; each against naive."""
    from pipeline.cosim.compiled import CompiledClosedLoop
    from pipeline.cosim.master import ClosedLoop

    fmu, search = bench.fmu, bench.search
    timings = {}

    def add(name, seconds, n_sets, steps_ms):
        timings[name] = _timing(seconds, n_sets, steps_ms, bench.trial)

    naive = [naive_loop(fmu, 2.0) for _ in range(3)]  # the baseline of every ratio: the best of three too
    add(NAIVE, (min(w for w, _ in naive), min(c for _, c in naive)), 1, 1.0)
    add("fmu path (Python master), P=1", loop_seconds(ClosedLoop, fmu, 1, 3.0, repeats=1), 1, 1.0)
    add("fmu path (Python master), P=20", loop_seconds(ClosedLoop, fmu, 20, 2.0, repeats=1), 20, 1.0)
    for label, steps, h in (
        ("default steps", {}, 1.0),
        (bench.search_label, search, search["communication_step_ms"]),
    ):
        for n in (1, 5, 20, 80):
            seconds = loop_seconds(CompiledClosedLoop, fmu, n, 10.0 if n < 20 else 3.0, **steps)
            add(f"compiled, {label}, P={n}", seconds, n, h)
        seconds = loop_seconds(CompiledClosedLoop, fmu, 20, 3.0, controller="passive", **steps)
        add(f"compiled, {label}, passive controller (the FMU step alone), P=20", seconds, 20, h)
        for variant in VARIANTS:
            cpu = min(floor_seconds(fmu, _experiment(3.0, **steps), 20, variant) for _ in range(3))
            add(f"physical limit, {label}: {variant}, P=20", (math.nan, cpu), 20, h)
    naive = timings[NAIVE]["cpu_us_per_simulated_ms_per_set"]
    for entry in timings.values():
        entry["speedup_vs_naive_per_simulated_second"] = naive / entry["cpu_us_per_simulated_ms_per_set"]
    return timings


def measure_step_accuracy(bench: Bench) -> dict:
    return step_accuracy(bench.fmu)


def measure_reset(bench: Bench) -> dict:
    return reset_cost(bench.fmu, 10, **bench.search)


def measure_workers(bench: Bench) -> dict:
    """The paper's epoch (20 particles, 60 s trials, about 0.4 s of work) on 1 and 2 workers: a smaller one
    times the pool's start of each batch rather than its scaling."""
    fmu, search = bench.fmu, bench.search
    one = swarm_seconds(fmu, 1, 20, 60.0, "compiled", repeats=3, **search)
    two = swarm_seconds(fmu, 2, 20, 60.0, "compiled", repeats=3, **search)
    return {
        "particles": 20,
        "trial_s": 60.0,
        "one_worker_s": one,
        "two_workers_s": two,
        "speedup": one / two,
        "two_cores": parallel_ceiling(fmu, 20, 60.0, **search),
    }


def measure_prts_protocol(bench: Bench) -> dict:
    return prts_protocol(bench.args.driven_fmu)


def measure_dask_overhead(bench: Bench) -> dict:
    particles = bench.profile.pso.n_particles
    return {
        "workers": 2,
        "particles": particles,
        "repeats": 9,
        "epochs": [dask_overhead(bench.fmu, 2, particles, t, 9, **bench.search) for t in (2.0, bench.trial)],
    }


def measure_paper_pso_projection(bench: Bench) -> dict:
    profile = bench.profile
    epoch = swarm_seconds(bench.fmu, 2, profile.pso.n_particles, bench.trial, profile.backend, **bench.search)
    epochs = 2 * (profile.pso.n_epochs + 1)
    return {"epoch_s": epoch, "epochs": epochs, "projected_wall_s": epoch * epochs, "workers": 2}


def measure_paper_pso(bench: Bench) -> dict | None:
    """With --full: the paper-scale PSO end to end, every epoch and with --stop-when converged."""
    if not bench.args.full:
        return None
    from pipeline.optimize.run import run_optimization

    profile, fmu = bench.profile, bench.fmu
    out = bench.args.out.parent / "paper_pso"
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    record = run_optimization(profile, fmu, out, workers=2, progress=None)
    wall = time.perf_counter() - start
    shutil.rmtree(out)
    start = time.perf_counter()
    converged = run_optimization(profile, fmu, out, workers=2, progress=None, stop_when="converged")
    return {
        "wall_s": wall,
        "workers": 2,
        "best_cost": record["stages"]["synapses"]["best_cost"],
        "seed_cost": record["seed_cost"],
        "stop_when_converged": {
            "wall_s": time.perf_counter() - start,
            "best_cost": converged["stages"]["synapses"]["best_cost"],
            "stopped_at_epochs": {s: r["epochs"] for s, r in converged["stages"].items()},
        },
    }


def measure_human_fit_generation(bench: Bench) -> dict:
    """A generation of the fit to people (the paper's [human_fit]: its population, 80-state PRTS cycles, on
    one worker's share, half the population on each of two): its candidates, around the study's PSO values
    with every option, run one closed loop each (as before) and as lanes of one loop (as the fit runs
    them), CPU seconds per candidate; and the whole fit's projection on two workers."""
    from analysis.humanfit import candidates, fit_problem, seed_values
    from analysis.subject import run_subjects
    from pipeline.study.balance import STUDY_PSO

    experiment, sizes = bench.profile.base_experiment, bench.profile.human_fit
    problem = fit_problem(experiment, seed_values(experiment, dict(STUDY_PSO)), bench.profile.tonic_range)
    rng = np.random.default_rng(0)
    width = problem.upper - problem.lower
    share = sizes["population"] // 2
    X = problem.lower + rng.uniform(0.25, 0.75, (share, problem.n_dims)) * width
    subjects = candidates(experiment, problem.names, X)
    driven = bench.args.driven_fmu

    def cpu(chunks) -> float:
        start = time.process_time()
        for chunk in chunks:
            run_subjects(driven, experiment, chunk, sizes["cycles"])
        return (time.process_time() - start) / len(subjects)

    run_subjects(driven, experiment, subjects[:1], 2)  # the library compiled and loaded once
    alone = cpu([[s] for s in subjects])
    together = cpu([subjects])
    generations = sizes["generations"] + 1
    return {
        "population": sizes["population"],
        "candidates_per_worker": share,
        "cycles": sizes["cycles"],
        "cpu_s_per_candidate_alone": alone,
        "cpu_s_per_candidate_in_lockstep": together,
        "speedup": alone / together,
        "projected_fit_wall_s_two_workers": together * share * generations,
        "projected_20x200_wall_s_two_workers": together * 10 * 201,
    }


def measure_replication(bench: Bench) -> dict:
    return replication_times(bench.fmu, bench.profile, bench.args.full, bench.results)


def measure_two_fmu_trial(bench: Bench) -> dict:
    from pipeline.export.ssp.trial import two_fmu_trial

    return two_fmu_trial(bench.fmu, bench.args.out.parent / "ssp", bench.trial)


def measure_peak_memory(bench: Bench) -> dict:
    return peak_memory_mib()


def measure_command_peak_memory(bench: Bench) -> dict:
    scratch = bench.args.out.parent / "commands"
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir(parents=True)
    return command_peak_memory(
        {
            # the study's first stage to convergence, on two workers: the search's memory
            "optimize": "pipeline optimize --profile paper --stage tonic --workers 2".split()
            + ["--stop-when", "converged", "--fmu", str(bench.fmu), "--out", str(scratch / "optimize")],
            # Peterka's protocol with its recordings for the linearizations: the largest single analysis
            "frequency": "analysis frequency --profile paper".split()
            + ["--fmu", str(bench.args.driven_fmu), "--out", str(scratch / "frequency")],
        },
        scratch,
    )


def measure_goals(bench: Bench) -> list[dict]:
    return goals(bench.results, "compiled, default steps, P=20", f"compiled, {bench.search_label}, P=20")


#: the bench: each measurement's entry in results.json and the function that measures it (None: no
#: entry), in the order they run; the later ones read the earlier ones' results
MEASUREMENTS = (
    ("timings", measure_timings),
    ("step_accuracy", measure_step_accuracy),
    ("reset", measure_reset),
    ("workers", measure_workers),
    ("prts_protocol", measure_prts_protocol),
    ("human_fit_generation", measure_human_fit_generation),
    ("dask_overhead", measure_dask_overhead),
    ("paper_pso_projection", measure_paper_pso_projection),
    ("paper_pso_measured", measure_paper_pso),
    ("replication", measure_replication),
    ("two_fmu_trial", measure_two_fmu_trial),
    ("peak_memory", measure_peak_memory),
    ("command_peak_memory", measure_command_peak_memory),
    ("goals", measure_goals),
)


def run(args: argparse.Namespace) -> int:
    from fmu.freshness import require_current_fmu

    check_new_file(args.out, args.force)
    require_current_fmu(args.fmu)
    require_current_fmu(args.driven_fmu)
    bench = Bench(args)
    bench.results["trial_s"] = bench.trial
    for key, measure in MEASUREMENTS:
        entry = measure(bench)
        if entry is not None:
            bench.results[key] = entry
    write_json(args.out, bench.results)
    for line in summary_lines(bench.results):
        print(line)
    print(f"wrote {args.out}")
    return 0

"""The bench's summary: the goals of docs/performance.md with a run's measurements (written into
results.json), and the lines ``python -m analysis bench`` prints from the results, one function a
measurement, in the order of :data:`SUMMARY`."""

from __future__ import annotations

from collections.abc import Iterator


def _timings(results: dict) -> Iterator[str]:
    yield (
        f"{'path':92s} {'batch':>5s} {'CPU us/step':>12s} {'wall us/step':>12s} {'us/sim. ms':>10s} "
        f"{'x naive':>8s}"
    )
    for name, t in results["timings"].items():
        yield (
            f"{name:92s} {t['batch']:5d} {t['cpu_us_per_step_per_set']:12.3f} "
            f"{t['wall_us_per_step_per_set']:12.3f} {t['cpu_us_per_simulated_ms_per_set']:10.3f} "
            f"{t['speedup_vs_naive_per_simulated_second']:8.1f}"
        )


def _step_accuracy(results: dict) -> Iterator[str]:
    for row in results["step_accuracy"]["rows"]:
        yield (
            f"accuracy {row['reading']:17s} {row['parameters']:5s} "
            f"{row['communication_step_ms']:g}/{row['sns_step_ms']:g} ms tol {row['fmu_tolerance']:g}: "
            f"max |angle diff| {row['max_body_angle_difference_deg']:.2e} deg, cost {row['cost']:.5f} "
            f"({100 * row['cost_relative_difference']:+.3f} %)"
        )


def _reset(results: dict) -> Iterator[str]:
    r = results["reset"]
    yield (
        f"reset and start of {r['batch']} runs: {1000 * r['start_cpu_s']:.1f} ms CPU, "
        f"{100 * r['share']:.2f} % of their 60 s batch"
    )


def _workers(results: dict) -> Iterator[str]:
    w = results["workers"]
    yield (
        f"swarm of {w['particles']} ({w['trial_s']:g} s trials): 1 worker {w['one_worker_s']:.2f} s, "
        f"2 workers {w['two_workers_s']:.2f} s, speed-up {w['speedup']:.2f}"
    )


def _dask_overhead(results: dict) -> Iterator[str]:
    d = results["dask_overhead"]
    for row in d["epochs"]:
        yield (
            f"Dask (local cluster, {d['workers']} workers) vs local pool, {d['particles']} particles x "
            f"{row['trial_s']:g} s: {row['dask_epoch_s']:.3f} s vs {row['pool_epoch_s']:.3f} s per epoch, "
            f"overhead {1000 * row['overhead_per_epoch_s']:.0f} ms ({row['overhead_percent']:.1f} %)"
        )


def _prts_protocol(results: dict) -> Iterator[str]:
    r = results["prts_protocol"]
    yield (
        f"Peterka's protocol ({len(r['conditions'])} PRTS conditions + quiet stance,"
        f" {r['simulated_s'] / 60:.0f} simulated min): co-simulation {r['simulation_wall_s']:.1f} s"
        f" ({r['simulated_s_per_wall_s']:.0f}x real time), with FRFs and linearizations"
        f" {r['protocol_wall_s']:.1f} s"
    )


def _human_fit_generation(results: dict) -> Iterator[str]:
    r = results["human_fit_generation"]
    yield (
        f"fit to people: {r['cpu_s_per_candidate_alone']:.2f} CPU s per candidate alone,"
        f" {r['cpu_s_per_candidate_in_lockstep']:.2f} s with {r['candidates_per_worker']} in lockstep"
        f" ({r['speedup']:.2f}x); the paper's fit projected"
        f" {r['projected_fit_wall_s_two_workers'] / 60:.1f} min,"
        f" 20 x 200 {r['projected_20x200_wall_s_two_workers'] / 60:.0f} min on two workers"
    )


def _paper_pso(results: dict) -> Iterator[str]:
    p = results["paper_pso_projection"]
    yield (
        f"paper PSO: {p['epoch_s']:.2f} s per epoch x {p['epochs']} epochs = "
        f"{p['projected_wall_s'] / 60:.1f} min projected"
    )
    if "paper_pso_measured" in results:
        m = results["paper_pso_measured"]
        c = m["stop_when_converged"]
        yield (
            f"paper PSO measured: {m['wall_s']:.0f} s, best cost {m['best_cost']:.7f}; with --stop-when "
            f"converged {c['wall_s']:.0f} s (stages stopped at epochs {c['stopped_at_epochs']}), best cost "
            f"{c['best_cost']:.7f}"
        )


def _replication(results: dict) -> Iterator[str]:
    r = results["replication"]
    yield (
        f"replication screening ({r['screening_points']} points): {r['screening_projected_s'] / 60:.1f} min "
        f"projected from {r['sample_points']} points"
        + (f", {r['screening_measured_s'] / 60:.1f} min measured" if "screening_measured_s" in r else "")
        + f"; {r['seeds']}-seed PSO: {r['multi_seed_pso_s'] / 60:.1f} min ({r['multi_seed_pso_basis']})"
    )


def _two_fmu_trial(results: dict) -> Iterator[str]:
    t = results["two_fmu_trial"]
    walls, diffs = t["wall_s"], t["max_difference_vs_python_master"]
    yield (
        f"two FMUs, {t['trial_s']:g} s trial: fmpy's SSP master {walls['fmpy_ssp_master']:.2f} s, our "
        f"two-FMU mode {walls['two_fmu_mode']:.2f} s, Python master {walls['python_master']:.2f} s; max "
        f"|angle| difference {diffs['two_fmu_mode']['body_angle_deg']:.1e} (two-FMU mode), "
        f"{diffs['fmpy_ssp_master']['body_angle_deg']:.1e} deg (fmpy)"
    )


def _two_cores(results: dict) -> Iterator[str]:
    w = results["workers"]["two_cores"]
    yield (
        f"two busy cores: a batch of {w['batch']} takes {w['slowdown']:.3f}x its CPU time alone, so two "
        f"workers can gain at most {w['ceiling_speedup']:.2f}x"
    )


def _peak_memory(results: dict) -> Iterator[str]:
    m = results["peak_memory"]
    yield (
        f"peak memory of the bench process (everything above in one process): {m['self_MiB']:.0f} MiB, "
        f"{m['largest_child_MiB']:.0f} MiB (its largest worker)"
    )
    for c in results["command_peak_memory"].values():
        yield f"peak memory of `{c['command']}`: {c['peak_MiB']:.0f} MiB (its largest process)"


def _goals(results: dict) -> Iterator[str]:
    for goal in results["goals"]:
        yield f"goal {goal['goal']}: {goal['measured']} ({goal['status']})"


#: the summary's parts, in the order they are printed
SUMMARY = (
    _timings,
    _step_accuracy,
    _reset,
    _workers,
    _dask_overhead,
    _prts_protocol,
    _human_fit_generation,
    _paper_pso,
    _replication,
    _two_fmu_trial,
    _two_cores,
    _peak_memory,
    _goals,
)


def summary_lines(results: dict) -> Iterator[str]:
    """The lines the bench prints of its results (results.json's content)."""
    for part in SUMMARY:
        yield from part(results)


def goals(results: dict, default_row: str, search_row: str) -> list[dict]:
    """The goals of docs/performance.md with this run's measurements."""

    def goal(text, measured, met, unit=""):
        status = "not measured" if met is None else "met" if met else "not met"
        return {
            "goal": text,
            "measured": f"{measured:.3g}{unit}" if measured is not None else None,
            "status": status,
        }

    timings = results["timings"]
    search = timings[search_row]["speedup_vs_naive_per_simulated_second"]
    default = timings[default_row]["speedup_vs_naive_per_simulated_second"]
    pso = results.get("paper_pso_measured", {}).get("wall_s")
    converged = results.get("paper_pso_measured", {}).get("stop_when_converged", {}).get("wall_s")
    memory = max(c["peak_MiB"] for c in results["command_peak_memory"].values())
    limits = [r for r in timings if r.startswith("physical limit") and "bare" in r]
    out = [
        goal("search steps >= 400x naive (P=20)", search, search >= 400, "x"),
        goal("default steps >= 120x naive (P=20)", default, default >= 120, "x"),
        goal(
            "1 -> 2 workers >= 1.9x", results["workers"]["speedup"], results["workers"]["speedup"] >= 1.9, "x"
        ),
        goal("paper-scale PSO <= 90 s measured (--full)", pso, None if pso is None else pso <= 90, " s"),
        goal(
            "paper-scale PSO with --stop-when converged <= 90 s measured (--full)",
            converged,
            None if converged is None else converged <= 90,
            " s",
        ),
        goal("peak memory <= 250 MiB per process (each command's largest)", memory, memory <= 250, " MiB"),
        goal("make pipeline (paper) <= 6 min", None, None),
    ]
    for row in limits:
        compiled = default_row if "default" in row else search_row
        gap = timings[compiled]["cpu_us_per_step_per_set"] / timings[row]["cpu_us_per_step_per_set"]
        out.append(goal(f"gap of '{compiled}' to '{row}' (report)", gap, True, "x"))
    return out

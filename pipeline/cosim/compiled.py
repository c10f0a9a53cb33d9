"""The compiled evaluation path: the master's loop in C over the same FMU instances and the same SNS.

The FMU instances are created and initialized by fmpy exactly as in the Python master; only the loop
moves to C (c/closed_loop.c), calling the FMU binary's FMI functions through their addresses. The SNS
communication step (the plant-to-SNS map pipeline.study.signals.InputMap, `sns_substeps`
exponential-Euler steps, the motor outputs) is built by CasADi from the network's casadi_step, i.e. from
the same equation code the numpy path runs, and written as C over SIMD lanes, one lane per run
(pipeline/cosim/lanes.py), so that one vectorized evaluation advances every run's network.

The design's continuous values that a reading's screening or search varies (the Sum neurons' bias, the
angle and tension gains, the time constants) are inputs of that code ("runtime numbers") rather than
constants: one compiled library serves every design of a wiring, and the designs of a batch may differ.
Libraries are compiled once and cached, in the process and under fmu.paths.cache_dir("compiled"). A test
proves that both paths give the same trajectories (tests/cosim/test_compiled.py).
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import hashlib
import json
import logging
import os
import platform
import tempfile
from ctypes import POINTER, c_double, c_int, c_long, c_uint, c_void_p
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from fmu.compile import compile_shared_library
from fmu.paths import cache_dir
from pipeline.cosim.lanes import LANE_BLOCK, lanes_c_source
from pipeline.cosim.master import RECORDED_COLUMNS, ClosedLoop, Trajectories
from pipeline.cosim.plant import Failure
from pipeline.run.files import atomic_write_text
from pipeline.run.provenance import file_sha256
from pipeline.sns.model import SpecError
from pipeline.sns.network import CompiledNetwork
from pipeline.study.balance import BalanceDesign, build_balance_network, tension_gain_for
from pipeline.study.readings import STRUCTURE_VALUES, UNKNOWNS, Unknown
from pipeline.study.signals import PLANT_OUTPUTS, InputMap, input_map

log = logging.getLogger("pipeline.cosim.compiled")

C_SOURCE = Path(__file__).resolve().parent / "c" / "closed_loop.c"
#: trial-steps per call of the C loop: about 0.1-0.2 s of work (1-5 us per step and trial)
CHUNK_TRIAL_STEPS = 40_000


class _FmiCalls(ctypes.Structure):
    _fields_ = [("set_real", c_void_p), ("do_step", c_void_p), ("get_real", c_void_p)]


@dataclass(frozen=True)
class RuntimeNumbers:
    """The numbers of the SNS communication step that the compiled code takes as inputs: entries (row,
    column) of the current map's A, then (field, column) entries of the network's numbers."""

    map_entries: tuple[tuple[int, int], ...]
    network_entries: tuple[tuple[str, int], ...]

    def values(self, network: CompiledNetwork, a: np.ndarray) -> np.ndarray:
        return np.concatenate([[a[i, j] for i, j in self.map_entries], network.numbers(self.network_entries)])

    def __len__(self) -> int:
        return len(self.map_entries) + len(self.network_entries)


def _design_numbers(design: BalanceDesign, t_max: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The current map's A and the network's numbers by field, for a design (its tension gain from t_max)."""
    design = dataclasses.replace(design, tension_gain_nA_per_N=tension_gain_for(t_max, design))
    return input_map(design).A, CompiledNetwork(build_balance_network(design))._base


#: the T_max with which the probes set the tension gain (any positive tension moves the same entries)
_PROBE_T_MAX_N = 1000.0


def _continuous_design_values() -> tuple[Unknown, ...]:
    """The continuous design values a search moves: the readings' unknowns and the structure options'."""
    readings = tuple(u for u in UNKNOWNS if u.target == "design" and not u.is_choice)
    return readings + tuple(u for values in STRUCTURE_VALUES.values() for u in values)


@functools.lru_cache(maxsize=64)
def _runtime_numbers(design_json: str) -> RuntimeNumbers:
    design = BalanceDesign(**json.loads(design_json))
    t_max = _PROBE_T_MAX_N
    a, numbers = _design_numbers(design, t_max)
    map_entries, network_entries = set(), set()
    for unknown in _continuous_design_values():
        name = unknown.name
        for value in (unknown.low, unknown.high):
            try:
                a_moved, moved = _design_numbers(dataclasses.replace(design, **{name: value}), t_max)
            except SpecError:  # a value the network refuses with this design: it just stays a constant
                continue
            if a_moved.shape != a.shape or any(moved[f].shape != numbers[f].shape for f in numbers):
                continue  # a change of structure: not a number (the cache key separates such designs)
            map_entries |= {(int(i), int(j)) for i, j in zip(*np.nonzero(a_moved != a), strict=True)}
            for field, row in numbers.items():
                network_entries |= {(field, int(c)) for c in np.flatnonzero(moved[field][0] != row[0])}
    return RuntimeNumbers(tuple(sorted(map_entries)), tuple(sorted(network_entries)))


def runtime_numbers(loop: ClosedLoop) -> RuntimeNumbers:
    """The numbers the continuous design values move (the readings' unknowns and the structure options'
    values, pipeline/study/readings.py), found by moving each to both ends of its range: the entries of
    the current map and of the network that change. Which entries are inputs never changes a result, only
    which designs share a library."""
    fields = {f.name: getattr(loop.design, f.name) for f in dataclasses.fields(BalanceDesign)}
    fields["free_parameters"] = dict(fields["free_parameters"])
    fields["tension_gain_nA_per_N"] = None
    return _runtime_numbers(json.dumps(fields, sort_keys=True))


def sns_comm_function(loop: ClosedLoop, runtime: RuntimeNumbers) -> ca.Function:
    """casadi Function sns_comm_step(V, y, p, q) -> (V_next, motor) for one communication step; q holds
    the runtime numbers."""
    sim = loop.experiment.simulation
    net = loop.network
    q = ca.SX.sym("q", len(runtime))
    step = net.casadi_step(runtime=runtime.network_entries)
    a, b = loop.input_map.A, loop.input_map.b
    a_sx = ca.SX(ca.DM(a))
    for k, (i, j) in enumerate(runtime.map_entries):
        a_sx[i, j] = q[k]
    q_network = q[len(runtime.map_entries) :]
    V0 = ca.SX.sym("V", net.n_neurons)
    y = ca.SX.sym("y", len(PLANT_OUTPUTS))
    p = ca.SX.sym("p", len(net.free_parameters))
    currents = ca.mtimes(a_sx, y) + ca.DM(b)
    V = V0
    dt = sim.communication_step_ms / sim.sns_substeps
    for _ in range(sim.sns_substeps):
        V = step(V, currents, p, dt, *([q_network] if runtime.network_entries else []))
    motor = ca.vertcat(*[V[net.index(net.spec.outputs[name])] for name in ("motor_cw", "motor_ccw")])
    # common-subexpression elimination merges what the unrolled sub-steps share (about 12 % faster)
    return ca.Function(
        "sns_comm_step", [V0, y, p, q], [V, motor], ["V", "y", "p", "q"], ["V_next", "motor"], {"cse": True}
    )


def _machine() -> str:
    """What a library compiled for this processor depends on (its instruction-set extensions)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        cpu = next(line for line in lines if line.startswith(("flags", "Features")))
    except (OSError, StopIteration):
        cpu = platform.processor()
    return f"{platform.system()} {platform.machine()} {cpu}"


def compile_flags() -> tuple[str, ...]:
    """The lanes' code generation: this processor's vector units and, on x86-64 Linux, glibc's vector math
    (libmvec). Elsewhere the portable C99 loop (still vectorized by the compiler where it can)."""
    flags = ("-fopenmp-simd",)
    if platform.system() == "Linux" and platform.machine() == "x86_64":
        # 512-bit vectors where the processor has them (gcc prefers 256 by default): measured 1.3x faster
        flags += ("-march=native", "-mprefer-vector-width=512")
        flags += ("-fno-math-errno", "-DLANES_VECTOR_MATH", "-lmvec")
    return flags


#: libraries loaded in this process, by the numbers that determine their code
_LIBRARIES: dict[str, ctypes.CDLL] = {}


def _code_key(loop: ClosedLoop, runtime: RuntimeNumbers) -> str:
    """A digest of everything the generated SNS code depends on: the network's numbers (its runtime
    entries excluded), its wiring and free parameters, the current map (its runtime entries excluded), the
    SNS steps. Cheap to compute, so that a loop of a known design does not regenerate anything."""
    return _code_digest(loop.network, loop.input_map, loop.experiment.simulation, runtime)


def _code_digest(net: CompiledNetwork, current_map: InputMap, sim, runtime: RuntimeNumbers) -> str:
    digest = hashlib.sha256()
    masked = {f: v.copy() for f, v in net._base.items()}
    for field, column in runtime.network_entries:
        masked[field][0, column] = np.nan
    a, b = current_map.A.copy(), current_map.b
    for i, j in runtime.map_entries:
        a[i, j] = np.nan
    for array in (*(masked[f] for f in sorted(masked)), *net.topology.matrices(), a, b):
        digest.update(np.ascontiguousarray(array, dtype=float).tobytes())
    digest.update(repr([(f, c.tolist()) for f, c in net._targets]).encode())
    digest.update(repr((runtime, net.spec.outputs, sim.communication_step_ms, sim.sns_substeps)).encode())
    return digest.hexdigest()


def _library(loop: ClosedLoop, runtime: RuntimeNumbers) -> ctypes.CDLL:
    key = _code_key(loop, runtime)
    if key not in _LIBRARIES:
        _LIBRARIES[key] = ctypes.CDLL(str(_build_library(sns_comm_function(loop, runtime))))
    return _LIBRARIES[key]


def _build_library(function: ca.Function) -> Path:
    generated = lanes_c_source(function, "sns_comm_lanes")
    flags = compile_flags()
    digest = hashlib.sha256(
        (generated + C_SOURCE.read_text() + " ".join(flags) + _machine()).encode()
    ).hexdigest()[:16]
    target = cache_dir("compiled") / digest / "closed_loop.so"
    record = target.with_suffix(".sha256")
    if target.is_file():
        # a truncated or modified library would crash the process that loads it (SIGBUS): check it first
        if record.is_file() and record.read_text().strip() == file_sha256(target):
            return target
        log.warning("the cached closed-loop library %s is damaged or unrecorded; compiling it again", target)
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "sns_comm_lanes.c"
        source.write_text(generated)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp_target = target.with_suffix(f".{os.getpid()}.tmp")
        compile_shared_library([C_SOURCE, source], tmp_target, [], hide_symbols=False, extra_flags=flags)
        # the record first: a library under its name always has one (concurrent builders write the same bytes)
        atomic_write_text(record, file_sha256(tmp_target) + "\n")
        os.replace(tmp_target, target)
    return target


class CompiledClosedLoop(ClosedLoop):
    """A ClosedLoop whose run() loops in C; same inputs, same outputs, same FMU instances."""

    def __init__(self, fmu_path, experiment, n_sets: int = 1, record_states: bool = False, designs=None):
        """designs: optionally, each run's own design values (a mapping of BalanceDesign fields over the
        experiment's [design], as an experiment's [design] section gives them). The runs of one loop may
        differ in the continuous values that are runtime numbers (the readings' unknowns and the structure
        options' values), not in the wiring; a design of another wiring is refused."""
        super().__init__(fmu_path, experiment, n_sets, record_states)
        self.runtime = runtime_numbers(self)
        if designs is None:
            self._lanes = None
            numbers = np.tile(self.runtime.values(self.network, self.input_map.A), (n_sets, 1))
        else:
            self._lanes = self._lane_designs(designs)
            numbers = np.array([self.runtime.values(net, m.A) for net, m in self._lanes])
        self._numbers = np.ascontiguousarray(numbers)
        run = _library(self, self.runtime).closed_loop_run
        run.restype = c_int
        run.argtypes = [
            POINTER(_FmiCalls),
            POINTER(c_void_p),
            c_int,
            c_long,
            c_long,
            c_long,
            c_double,
            c_int,
            c_int,
            POINTER(c_uint),
            c_int,
            POINTER(c_double),
            POINTER(c_uint),
            c_int,
            c_int,
            POINTER(c_double),
            c_int,
            POINTER(c_double),
            c_int,
            POINTER(c_double),
            c_int,
            POINTER(c_double),
            POINTER(c_double),
            POINTER(c_double),
            c_long,
            c_int,
            POINTER(c_long),
            c_long,
        ]
        self._run = run
        dll = self.plant.instances[0].dll
        self._calls = _FmiCalls(
            *(
                ctypes.cast(getattr(dll, f), c_void_p).value
                for f in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
            )
        )

    def _lane_designs(self, designs) -> list[tuple[CompiledNetwork, InputMap]]:
        """Each run's network and current map, checked to share this loop's generated code."""
        designs = list(designs)
        if len(designs) != self.n_sets:
            raise ValueError(f"this closed loop runs {self.n_sets} runs, got {len(designs)} designs")
        key = _code_key(self, self.runtime)
        lanes = []
        for i, values in enumerate(designs):
            lane = dataclasses.replace(self.experiment, design={**self.experiment.design, **values})
            _, current_map, net = self.design_of(lane)
            if _code_digest(net, current_map, self.experiment.simulation, self.runtime) != key:
                raise ValueError(
                    f"run {i}'s design {dict(values)} changes the network's wiring or a number that is not"
                    " a runtime input; the runs of one closed loop may differ only in runtime numbers"
                )
            lanes.append((net, current_map))
        return lanes

    def start_run(self, free_parameters=None, plant_overrides=None, platform=None):
        state = super().start_run(free_parameters, plant_overrides, platform)
        if self._lanes is not None:  # each run at rest in its own design, as it would be alone
            for i, (net, current_map) in enumerate(self._lanes):
                params = net.parameters(state.free[i : i + 1])
                state.voltages[i] = net.initial_state(params, I_app=current_map.currents(state.y[i : i + 1]))[
                    0
                ]
            state.update_motor(self.network)
        return state

    def run(self, free_parameters=None, plant_overrides=None, platform=None, progress=None) -> Trajectories:
        sim = self.experiment.simulation
        h_s = sim.communication_step_s
        n_steps = self.n_steps
        n_rec = n_steps // sim.record_every + 1
        platform = self.platform_inputs(platform)
        state = self.start_run(free_parameters, plant_overrides, platform)
        free, y, V, motor, passive = state.free, state.y, state.voltages, state.motor, state.passive
        n_out = len(self.plant.output_names)
        n_neurons = self.network.n_neurons
        n_recorded = n_neurons if self.record_states else 0
        record = np.empty((self.n_sets, n_rec, n_out + 2 + n_recorded))
        record[:, 0, :n_out], record[:, 0, n_out : n_out + 2] = y, motor
        record[:, 0, n_out + 2 :] = V[:, :n_recorded]
        failed_at = np.zeros(self.n_sets, dtype=np.int64)
        numbers = self._numbers
        components = (c_void_p * self.n_sets)(*[s.component for s in self.plant.instances])
        inputs = self.plant.input_names
        in_vr = (c_uint * len(inputs))(*[self.fmu.vr[n] for n in inputs])
        out_vr = (c_uint * n_out)(*[self.fmu.vr[n] for n in self.plant.output_names])
        stride = -(-self.n_sets // LANE_BLOCK) * LANE_BLOCK

        def ptr(a, kind=c_double):
            return a.ctypes.data_as(POINTER(kind))

        # the C loop runs in chunks of about CHUNK_TRIAL_STEPS trial-steps (a fraction of a second), so
        # that signals are handled and progress is reported between them
        chunk = max(1, CHUNK_TRIAL_STEPS // self.n_sets)
        for begin in range(0, n_steps, chunk):
            end = min(begin + chunk, n_steps)
            status = self._run(
                ctypes.byref(self._calls),
                components,
                self.n_sets,
                n_steps,
                begin,
                end,
                h_s,
                sim.record_every,
                int(passive),
                in_vr,
                len(inputs),
                None if platform is None else ptr(platform),
                out_vr,
                n_out,
                len(PLANT_OUTPUTS),
                ptr(V),
                n_neurons,
                ptr(free),
                free.shape[1],
                ptr(numbers),
                numbers.shape[1],
                ptr(motor),
                ptr(y),
                ptr(record),
                n_rec,
                int(self.record_states),
                ptr(failed_at, c_long),
                stride,
            )
            if status == -2:
                raise MemoryError("the compiled closed loop could not allocate its lanes")
            if status < 0:
                raise RuntimeError("the compiled closed loop was called with inconsistent sizes")
            if progress is not None:
                progress(end * h_s)
        for i, k in enumerate(failed_at):
            if k >= 0:
                reason = f"an FMI call failed or returned non-finite outputs: {self.plant.logs[i].last()}"
                self.plant.failures[i] = Failure(k * h_s, reason)
        index = {name: j for j, name in enumerate(self.plant.output_names)}
        data = {
            column: record[:, :, index[output]] * scale
            for column, (output, scale) in RECORDED_COLUMNS.items()
        }
        data["motor_v_cw_mV"] = record[:, :, n_out]
        data["motor_v_ccw_mV"] = record[:, :, n_out + 1]
        return Trajectories(
            np.arange(n_rec) * (sim.record_every * h_s),
            data,
            list(self.plant.failures),
            states={name: record[:, :, index[name]] for name in self.state_names}
            if self.record_states
            else None,
            voltages=record[:, :, n_out + 2 :] if self.record_states else None,
        )

"""Measure memory across many FMU instantiate/free cycles or steps. Run by test_memory.py in a fresh
process (so that nothing else allocates meanwhile); not collected by pytest.

    python rss_probe.py FMU PHASE COUNT

PHASE is `raw-cycles` (fmi2Instantiate, initialize, fmi2FreeInstance through one ctypes handle: the FMU
alone), `runtime-cycles` (fmu.runtime.LoadedFmu.instantiate, initialize, free: the pipeline's path),
`raw-steps` (fmi2DoStep through ctypes) or `batch-steps` (pipeline.cosim.plant.PlantBatch.step: set inputs,
step, get outputs, check). Prints one JSON line with, after a warm-up of a third of COUNT and after COUNT
more: the resident set size (KiB) and the bytes malloc has handed out and not got back (mallinfo2: the
FMU allocates through calloc, so its leaks show there to the byte, unlike in the page-granular RSS).
"""

from __future__ import annotations

import ctypes
import gc
import json
import sys
import time
from pathlib import Path

import numpy as np

from fmu.runtime import LoadedFmu, MessageLog


def rss_kib() -> int:
    """The current resident set size (Linux /proc)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks")
        + ("fordblks", "keepcost")
    ]


_libc = ctypes.CDLL(None)
_libc.mallinfo2.restype = _MallInfo2


def malloc_in_use() -> int:
    """Bytes allocated with malloc/calloc and not freed (glibc >= 2.33), mmapped blocks included."""
    info = _libc.mallinfo2()
    return int(info.uordblks + info.hblkhd)


def raw_cycles(fmu: LoadedFmu):
    dll = ctypes.CDLL(str(Path(fmu._dir) / "binaries" / "linux64" / f"{fmu.path.stem}.so"))
    dll.fmi2Instantiate.restype = ctypes.c_void_p
    dll.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p]
    dll.fmi2Instantiate.argtypes += [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    dll.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    dll.fmi2ExitInitializationMode.argtypes = [ctypes.c_void_p]
    dll.fmi2EnterInitializationMode.argtypes = [ctypes.c_void_p]
    log = MessageLog()
    callbacks = ctypes.byref(log.callbacks)
    guid = fmu.guid.encode()

    def cycle():
        c = dll.fmi2Instantiate(b"cycle", 1, guid, b"", callbacks, 0, 0)
        if not c:
            raise RuntimeError(f"fmi2Instantiate failed: {log.last()}")
        if dll.fmi2EnterInitializationMode(c) or dll.fmi2ExitInitializationMode(c):
            raise RuntimeError(f"initialization failed: {log.last()}")
        dll.fmi2FreeInstance(c)

    return cycle


def runtime_cycles(fmu: LoadedFmu):
    # one instance stays alive, as in a PSO worker, so that fmpy's freeInstance (which also dlcloses its
    # handle) never unloads the library: the cycles measure instances, not reloading the binary
    anchor = fmu.instantiate(name="anchor")

    def cycle():
        s = fmu.instantiate(name="cycle")
        s.setupExperiment()
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.freeInstance()

    cycle.anchor = anchor
    return cycle


def raw_steps(fmu: LoadedFmu):
    s = fmu.instantiate(name="steps")
    s.setupExperiment()
    s.setReal([fmu.vr["motor_v_cw"], fmu.vr["motor_v_ccw"]], [-50.0, -57.0])  # both muscles pull
    s.enterInitializationMode()
    s.exitInitializationMode()
    do_step = s.dll.fmi2DoStep
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    do_step.restype = ctypes.c_int
    component = ctypes.c_void_p(s.component)
    h = 1e-3
    state = {"k": 0}

    def step():
        k = state["k"]
        if do_step(component, k * h, h, 1) != 0:
            raise RuntimeError(f"fmi2DoStep failed at step {k}: {s.message_log.last()}")
        state["k"] = k + 1

    step.instance = s
    return step


def batch_steps(fmu: LoadedFmu):
    from pipeline.cosim.plant import PlantBatch

    batch = PlantBatch(fmu, 1)
    batch.start({}, 1e-6)
    h = 1e-3
    state = {"k": 0}
    inputs = np.empty((1, 2))

    def step():
        k = state["k"]
        inputs[0] = (-52.0 + 6.0 * np.sin(0.01 * k), -55.0 + 6.0 * np.cos(0.013 * k))
        batch.step(k * h, h, inputs)
        state["k"] = k + 1

    step.batch = batch
    return step


PHASES = {
    "raw-cycles": raw_cycles,
    "runtime-cycles": runtime_cycles,
    "raw-steps": raw_steps,
    "batch-steps": batch_steps,
}


def main(argv: list[str]) -> None:
    path, phase, count = Path(argv[1]), argv[2], int(argv[3])
    with LoadedFmu(path) as fmu:
        action = PHASES[phase](fmu)
        record = {"phase": phase, "count": count}
        for label, n in (("before", max(count // 3, 1)), ("after", count)):
            started = time.perf_counter()
            for _ in range(n):
                action()
            gc.collect()
            record |= {f"rss_{label}_kib": rss_kib(), f"malloc_{label}_bytes": malloc_in_use()}
            record[f"seconds_{label}"] = time.perf_counter() - started
        batch = getattr(action, "batch", None)
        if batch is not None:
            batch.raise_if_failed()
    print(json.dumps(record))


if __name__ == "__main__":
    main(sys.argv)

"""A worker plugin for the tests (imported by the workers): make a worker die in the middle of a batch."""

from __future__ import annotations

import os
import threading
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin


class ExitDuringBatch(WorkerPlugin):
    """The first worker to start its `nth` batch exits (os._exit) `delay_s` into it, like a node lost
    mid-task. The marker file, created exclusively, makes that happen once per test, also after the
    nanny restarts the worker (which sets the plugin up again); it records the interrupted task."""

    name = "test-exit-during-batch"

    def __init__(self, marker: Path, nth: int, delay_s: float = 0.05):
        self.marker = str(marker)
        self.nth = nth
        self.delay_s = delay_s
        self.started = 0

    def setup(self, worker) -> None:
        self.worker = worker

    def transition(self, key, start, finish, **kwargs) -> None:
        if finish != "executing" or "run_on_worker" not in str(key):
            return
        self.started += 1
        if self.started != self.nth:
            return
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.write(fd, f"{self.worker.address} {key}\n".encode())
        os.close(fd)
        threading.Timer(self.delay_s, os._exit, (1,)).start()

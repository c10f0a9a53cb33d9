"""Progress reporting: a callback interface, and the default report (pipeline.run.progress: a bar on a
terminal, periodic log lines otherwise)."""

from __future__ import annotations

import time
from dataclasses import dataclass

from pipeline.run.progress import Progress


@dataclass(frozen=True)
class ProgressUpdate:
    """What a progress callback receives after every epoch.

    ``eta_s`` extrapolates the mean duration of the epochs run in this process (a resumed run does not
    count the epochs done before it started); it is None before any epoch has been timed.
    """

    epoch: int
    n_epochs: int
    best_cost: float
    mean_cost: float
    spread: float
    n_penalized: int
    elapsed_s: float
    eta_s: float | None

    @classmethod
    def after(cls, record, n_epochs: int, elapsed_s: float, epochs_timed: int) -> ProgressUpdate:
        """The update after the epoch of ``record`` (an EpochRecord), ``epochs_timed`` epochs having run
        in ``elapsed_s`` in this process."""
        eta = elapsed_s / epochs_timed * (n_epochs - record.epoch) if epochs_timed else None
        return cls(
            record.epoch,
            n_epochs,
            record.best_cost,
            record.mean_cost,
            record.spread,
            record.n_penalized,
            elapsed_s,
            eta,
        )


class EpochProgress:
    """A progress callback that reports epochs through :class:`pipeline.run.progress.Progress`, labelled
    ``label`` (e.g. ``"optimize tonic"``); the bar starts at the first epoch it sees."""

    def __init__(self, label: str = "PSO", stream=None, interval_s=None):
        self.label = label
        self._stream = stream
        self._interval_s = interval_s
        self._progress: Progress | None = None
        #: the last epoch reported (None before the first)
        self.epoch: int | None = None

    def __call__(self, update: ProgressUpdate) -> None:
        if self._progress is None:
            self._progress = Progress(
                self.label,
                update.n_epochs,
                "epochs",
                stream=self._stream,
                interval_s=self._interval_s,
                start=max(update.epoch - 1, 0) if update.epoch else 0,
            )
        self.epoch = update.epoch
        status = {"best": f"{update.best_cost:.4e}"}
        if update.n_penalized:
            status["penalized"] = update.n_penalized
        self._progress.update(update.epoch, **status)
        if update.epoch >= update.n_epochs:
            self.close()

    def close(self) -> None:
        if self._progress is not None:
            self._progress.close()
            self._progress = None


def resolve_progress(progress):
    """Turn the ``progress`` argument of :func:`minimize` into a callable or None.

    ``"auto"``: an :class:`EpochProgress` (a bar on a terminal, a line every few seconds otherwise);
    ``None`` or ``False``: nothing; a callable: called with a :class:`ProgressUpdate` after every epoch.
    """
    if progress is None or progress is False:
        return None
    if isinstance(progress, str) and progress == "auto":
        return EpochProgress()
    if callable(progress):
        return progress
    raise ValueError(f"progress must be 'auto', None, False or a callable, got {progress!r}")


def epoch_hook(run, path, save_checkpoint, report, n_epochs, started, timed_from):
    """What an optimizer does after every epoch: rewrite the checkpoint at ``path`` (if any) with
    ``save_checkpoint(path, run.snapshot(), generator state)``, then ``report`` a :class:`ProgressUpdate`
    (if any). ``run`` has ``snapshot()``, ``rng`` and ``history``; the epochs after ``timed_from`` count as
    run in ``time.perf_counter() - started``."""

    def after_epoch():
        if path is not None:
            save_checkpoint(path, run.snapshot(), run.rng.bit_generator.state)
        if report is not None:
            record = run.history[-1]
            done = record.epoch - timed_from
            report(ProgressUpdate.after(record, n_epochs, time.perf_counter() - started, done))

    return after_epoch

"""Progress reporting: a callback interface and a default one-line text bar for terminals."""

import math
import sys
from dataclasses import dataclass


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


def format_duration(seconds):
    """``3725.2`` -> ``"1h02m05s"``; ``65`` -> ``"1m05s"``; ``None`` -> ``"?"``."""
    if seconds is None or not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours}h{minutes:02d}m{secs:02d}s"
    if minutes:
        return f"{minutes}m{secs:02d}s"
    return f"{secs}s"


class TextProgress:
    """A one-line progress bar, e.g. ``PSO [######------]  60/200  best 1.234e-02  ETA 3m12s``.

    Parameters
    ----------
    stream : file-like, optional
        Where to write; default ``sys.stderr`` (looked up at each call, so pytest capture works).
    width : int
        Number of bar characters.
    """

    def __init__(self, stream=None, width=24):
        self._stream = stream
        self._width = width

    def __call__(self, update):
        stream = self._stream if self._stream is not None else sys.stderr
        total = max(update.n_epochs, 1)
        filled = int(self._width * min(update.epoch, total) / total)
        bar = "#" * filled + "-" * (self._width - filled)
        digits = len(str(update.n_epochs))
        line = (
            f"\rPSO [{bar}] {update.epoch:>{digits}}/{update.n_epochs}  best {update.best_cost:.4e}  "
            f"ETA {format_duration(update.eta_s)}"
        )
        if update.n_penalized:
            line += f"  penalized {update.n_penalized}"
        end = "\n" if update.epoch >= update.n_epochs else ""
        stream.write(line + end)
        stream.flush()


def resolve_progress(progress):
    """Turn the ``progress`` argument of :func:`minimize` into a callable or None.

    ``"auto"``: a :class:`TextProgress` on stderr if stderr is a terminal, otherwise nothing (so logs
    and tests stay clean); ``None`` or ``False``: nothing; a callable: called with a
    :class:`ProgressUpdate` after every epoch.
    """
    if progress is None or progress is False:
        return None
    if isinstance(progress, str) and progress == "auto":
        isatty = getattr(sys.stderr, "isatty", None)
        return TextProgress() if isatty is not None and isatty() else None
    if callable(progress):
        return progress
    raise ValueError(f"progress must be 'auto', None, False or a callable, got {progress!r}")

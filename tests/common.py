"""Helpers shared across the test packages."""

from __future__ import annotations


def without_timing(value):
    """A JSON document without its wall times (wall_time_s, protocol_wall_time_s, ...) and provenance, which
    differ between equal runs, nor the seal of a sealed record (pipeline.cosim.runfiles.SEAL), a hash that
    covers its wall time."""
    if isinstance(value, dict):
        return {
            k: without_timing(v)
            for k, v in value.items()
            if k not in ("wall_time_s", "provenance", "content_sha256") and not k.endswith("_wall_time_s")
        }
    if isinstance(value, list):
        return [without_timing(v) for v in value]
    return value


def short_experiment(duration_s: float, window_start_s: float) -> str:
    """The TOML of an SNS experiment of duration_s seconds, its cost window from window_start_s to the end."""
    return (
        f'[experiment]\ncontroller = "sns"\nduration_s = {duration_s}\n'
        f"[cost]\nwindow_start_s = {window_start_s}\nwindow_end_s = {duration_s}\n"
    )


def assert_same_results(a, b) -> None:
    """Two folders hold the same results, at any depth: the same files, JSON files equal up to their wall
    times and provenance (and to the folder they lie in: paths under `a` read as under `b`), every other
    file (an optimizer's checkpoint too: a sealed envelope, no timing) equal byte for byte, but SVG figures
    (they carry their creation date and random ids) and the output folders' markers
    (pipeline.run.rundir.MARKER_NAME)."""
    import json
    from pathlib import Path

    from pipeline.run.rundir import MARKER_NAME

    a, b = Path(a), Path(b)

    def files(root: Path) -> list[str]:
        return sorted(
            str(p.relative_to(root))
            for p in root.rglob("*")
            if p.is_file() and p.name != MARKER_NAME and p.suffix != ".svg"
        )

    names = files(a)
    assert names == files(b)
    for name in names:
        if name.endswith(".json") and not Path(name).name.startswith("checkpoint"):
            ra = json.loads((a / name).read_text().replace(str(a), str(b)))
            rb = json.loads((b / name).read_text())
            assert without_timing(ra) == without_timing(rb), name
        else:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name

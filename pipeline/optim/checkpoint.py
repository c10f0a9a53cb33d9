"""Checkpoint files of every optimizer: plain JSON (nothing executable), a SHA-256 checksum, written
atomically; and the rules of a fresh and of a resumed run.

Layout: one header line of JSON, a newline, then the payload (UTF-8 JSON), e.g. the PSO's::

    {"format":"pipeline.optim.pso checkpoint","version":1,"payload_bytes":N,"payload_sha256":"<hex>"}
    {"result": {...PSOResult.to_dict()...}, "rng_state": {...}}

The checksum covers the payload's exact bytes, so any truncation or changed byte is detected without
depending on how JSON re-serializes numbers.
"""

import hashlib
import json
import os

from pipeline.optim.config import fingerprint, identity_differences


class CheckpointError(ValueError):
    """A checkpoint file is unreadable, truncated, corrupted or inconsistent."""


class CheckpointMismatchError(CheckpointError):
    """A valid checkpoint that belongs to a different run (problem or hyperparameters differ)."""


def encode_envelope(format_name, version, body):
    """The bytes of a checksummed checkpoint of any optimizer: the header line, then ``body`` as JSON."""
    payload = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")
    header = {
        "format": format_name,
        "version": version,
        "payload_bytes": len(payload),
        "payload_sha256": hashlib.sha256(payload).hexdigest(),
    }
    return json.dumps(header, sort_keys=True, separators=(",", ":")).encode("ascii") + b"\n" + payload


def _refuse_constant(name):
    raise ValueError(f"non-finite number {name} in JSON")


def decode_envelope(data, format_name, version, source="checkpoint"):
    """Parse and verify the bytes of :func:`encode_envelope`; returns the body.

    Raises :class:`CheckpointError` for a truncated, corrupted or foreign file."""
    newline = data.find(b"\n")
    if newline < 0:
        raise CheckpointError(f"{source}: no header line; the file is truncated or not a checkpoint")
    try:
        header = json.loads(data[:newline].decode("ascii"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise CheckpointError(f"{source}: unreadable header ({exc}); the file is corrupted") from exc
    if not isinstance(header, dict) or header.get("format") != format_name:
        raise CheckpointError(f"{source}: not a {format_name} (header {header!r})")
    if header.get("version") != version:
        raise CheckpointError(
            f"{source}: checkpoint format version {header.get('version')!r}; "
            f"this code reads version {version}"
        )
    expected_size, expected_sha = header.get("payload_bytes"), header.get("payload_sha256")
    if not isinstance(expected_size, int) or not isinstance(expected_sha, str):
        raise CheckpointError(f"{source}: header lacks payload_bytes/payload_sha256: {header!r}")
    payload = data[newline + 1 :]
    if len(payload) != expected_size:
        raise CheckpointError(
            f"{source}: payload is {len(payload)} bytes but the header says {expected_size}; "
            "the file is truncated or was modified"
        )
    actual_sha = hashlib.sha256(payload).hexdigest()
    if actual_sha != expected_sha:
        raise CheckpointError(
            f"{source}: payload checksum {actual_sha} does not match the header's {expected_sha}; "
            "the file is corrupted"
        )
    # From here on the bytes are exactly what we wrote; failures below mean a bug or a forged file.
    try:
        return json.loads(payload.decode("utf-8"), parse_constant=_refuse_constant)
    except ValueError as exc:
        raise CheckpointError(f"{source}: checksum is valid but the content is inconsistent: {exc}") from exc


def check_resumable(path):
    """The checkpoint a resumed run reads must be named and exist (PSO and CMA-ES alike)."""
    if path is None:
        raise ValueError("resume=True needs the checkpoint path to resume from")
    if not os.path.exists(path):
        raise FileNotFoundError(f"cannot resume: checkpoint {path!r} does not exist")


def prepare_fresh(path):
    """A fresh run never overwrites a checkpoint (it could be resumed instead); its folder is made."""
    if path is None:
        return
    if os.path.exists(path):
        raise FileExistsError(
            f"checkpoint {path!r} already exists: pass resume=True to continue that run, "
            "or remove the file to start afresh"
        )
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)


def require_same_run(path, expected, found, epochs_completed, n_epochs, owner):
    """A resumed run's checkpoint must hold the same run identity (``expected``: this run's, ``found``:
    the checkpoint's) and no more epochs than ``owner.n_epochs`` asks for."""
    if expected != found:
        diffs = "; ".join(identity_differences(expected, found))
        raise CheckpointMismatchError(
            f"checkpoint {path!r} belongs to a different run (fingerprint {fingerprint(found)[:12]}, "
            f"this run {fingerprint(expected)[:12]}): {diffs}"
        )
    if epochs_completed > n_epochs:
        raise CheckpointMismatchError(
            f"checkpoint {path!r} has {epochs_completed} completed epochs, more than "
            f"{owner}.n_epochs = {n_epochs}"
        )


def resume_or_start(path, resume, load_checkpoint, run_identity, problem, config):
    """The start of an optimizer's run. Resumed: ``load_checkpoint(path)`` (``(result, rng_state)``) of a
    checkpoint that exists, holds this run (``run_identity(problem, config)``) and no more epochs than
    ``config.n_epochs``. Fresh: None, once :func:`prepare_fresh` has made sure nothing is overwritten."""
    if not resume:
        prepare_fresh(path)
        return None
    check_resumable(path)
    result, rng_state = load_checkpoint(path)
    expected, found = run_identity(problem, config), run_identity(result.problem, result.config)
    require_same_run(path, expected, found, result.epochs_completed, config.n_epochs, type(config).__name__)
    return result, rng_state

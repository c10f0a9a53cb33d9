"""The PSO's checkpoint files, in the envelope of :mod:`pipeline.optim.checkpoint`::

{"format":"pipeline.optim.pso checkpoint","version":1,"payload_bytes":N,"payload_sha256":"<hex>"}
{"result": {...PSOResult.to_dict()...}, "rng_state": {...}}
"""

import os

import numpy as np

from pipeline.optim.checkpoint import CheckpointError, decode_envelope, encode_envelope
from pipeline.optim.pso.result import PSOResult
from pipeline.run.files import atomic_write_bytes

FORMAT = "pipeline.optim.pso checkpoint"
VERSION = 1
BIT_GENERATOR = "PCG64"
"""The optimizer always uses numpy's PCG64 (what ``numpy.random.default_rng`` returns)."""


def encode_checkpoint(result, rng_state):
    """The bytes of a checkpoint holding ``result`` and the generator state that follows it."""
    if rng_state.get("bit_generator") != BIT_GENERATOR:
        raise ValueError(f"rng_state is for {rng_state.get('bit_generator')!r}; expected {BIT_GENERATOR!r}")
    return encode_envelope(FORMAT, VERSION, {"result": result.to_dict(), "rng_state": rng_state})


def save_checkpoint(path, result, rng_state):
    """Atomically write a checkpoint of ``result`` and the RNG state (``Generator.bit_generator.state``)."""
    atomic_write_bytes(path, encode_checkpoint(result, rng_state))


def decode_checkpoint(data, source="checkpoint"):
    """Parse and verify checkpoint bytes. Returns ``(result, rng_state)``; raises :class:`CheckpointError`."""
    body = decode_envelope(data, FORMAT, VERSION, source)
    try:
        result = PSOResult.from_dict(body["result"])
        rng_state = body["rng_state"]
        generator = np.random.Generator(np.random.PCG64())
        if not isinstance(rng_state, dict) or rng_state.get("bit_generator") != BIT_GENERATOR:
            raise ValueError(f"rng_state is not a {BIT_GENERATOR} state")
        generator.bit_generator.state = rng_state
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{source}: checksum is valid but the content is inconsistent: {exc}") from exc
    return result, rng_state


def load_checkpoint(path):
    """Read and verify a checkpoint file. Returns ``(result, rng_state)``.

    ``result`` is the :class:`PSOResult` after the last completed epoch (useful to inspect a run in
    progress); ``rng_state`` restores the optimizer's generator.

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path``.
    CheckpointError
        If the file is truncated, corrupted, of another format, or internally inconsistent.
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        data = f.read()
    return decode_checkpoint(data, source=f"checkpoint {path!r}")

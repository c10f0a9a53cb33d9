"""Images inlined into the report's self-contained page, as data URIs."""

from __future__ import annotations

import base64
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def png_bytes_uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode()


def figure_uri(fig) -> str:
    """A matplotlib figure as a PNG data URI; the figure is closed."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return png_bytes_uri(buffer.getvalue())


def png_file_uri(path: Path, missing: type[Exception] = FileNotFoundError, hint: str = "") -> str:
    """A PNG file a step wrote, as a data URI; a missing file raises ``missing`` naming it and ``hint``."""
    if not path.is_file():
        raise missing(f"{path} is missing" + (f"; {hint}" if hint else ""))
    return png_bytes_uri(path.read_bytes())

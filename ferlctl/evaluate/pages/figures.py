"""Figures as embedded PNGs: matplotlib off-screen, one encoder, the colour map and colours all pages share."""

from __future__ import annotations

import base64
import html
import io
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from types import ModuleType

    from matplotlib.figure import Figure

CMAP = "viridis"  # the paper's low-blue-to-high-yellow scale
EMPTY = "#c8c8c8"  # map cells no test state falls in
#: the paper's orange (learned, FERL) and gray (random), the constant predictor's bar
LEARNED, RANDOM, CONSTANT = "tab:orange", "gray", "tab:green"


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the off-screen Agg backend (pages are drawn without a display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png(figure: Figure, *, tight: bool = True) -> str:
    """The figure as base64 PNG (100 dpi; cropped to what it draws unless the figure laid itself out: ``tight``
    draws it twice), closed afterwards."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100, bbox_inches="tight" if tight else None)
    pyplot().close(figure)
    return base64.b64encode(buffer.getvalue()).decode()


def img(data: str, alt: str) -> str:
    """An embedded PNG as an <img> (the page's content policy allows only data: images)."""
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def palette(count: int) -> list[str]:
    """``count`` hex colours evenly along the colour map, low to high (for pages that colour in the browser)."""
    import matplotlib as mpl
    import numpy as np

    return [mpl.colors.to_hex(c) for c in mpl.colormaps[CMAP](np.linspace(0, 1, count))]

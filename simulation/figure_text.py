"""Every text of a figure drawn as written: no mathtext, so a ``$`` in a name is a dollar sign.

Names from the user (suite cells, run and walk folders) end up in titles, legends and tick labels.
matplotlib reads a pair of ``$`` as mathtext and fails on what is not valid TeX. walkbench's own
labels use no mathtext, so a figure is made literal as a whole, just before it is drawn, without
touching matplotlib's process-wide settings.
"""

from __future__ import annotations

from typing import Any


def literal(fig: Any) -> Any:
    """Turn mathtext parsing off in every ``Text`` of ``fig`` (a ``matplotlib.figure.Figure``); return it."""
    from matplotlib.text import Text

    for text in fig.findobj(Text):
        text.set_parse_math(False)
    return fig

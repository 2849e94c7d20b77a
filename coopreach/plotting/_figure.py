"""The Figure class of every ``plot_*``: a matplotlib Figure that shows itself in Jupyter.

The figures are built without pyplot, so no backend registers them with IPython's display
machinery and a notebook cell would print ``<Figure size ... with 3 Axes>``. IPython (and
nbclient, headless) shows an object's ``_repr_png_`` instead; this class renders itself with
the Agg canvas at the project's :data:`~coopreach.plotting.figures.DPI`. Importing this module
imports matplotlib; :func:`~coopreach.plotting.figures.new_figure` imports it only when a
figure is made.
"""

from __future__ import annotations

import io

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


class NotebookFigure(Figure):
    """A :class:`matplotlib.figure.Figure` with a PNG representation for notebooks.

    :attr:`png_dpi` is the resolution of that PNG; :meth:`savefig` is unchanged.
    """

    png_dpi: float = 110.0

    def _repr_png_(self) -> bytes:
        """The figure as PNG bytes, at :attr:`png_dpi` (IPython's image representation)."""
        if self.canvas is None or not isinstance(self.canvas, FigureCanvasAgg):
            FigureCanvasAgg(self)  # a Figure made without pyplot has the base canvas
        buf = io.BytesIO()
        self.savefig(buf, format="png", dpi=self.png_dpi)
        return buf.getvalue()

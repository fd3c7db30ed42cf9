"""The interactive DOB explorer in the browser (``qarm-ctrl explore``).

:mod:`~qarm_ctrl.explore.compute` computes what the page shows with the library's own
analysis (``Design``, ``allmargin``, the response and sensitivity functions);
:mod:`~qarm_ctrl.explore.app` draws it with Panel and Bokeh; :func:`serve` runs the
page on a local Bokeh server (127.0.0.1, every script and style served by it).
Panel is the ``explore`` extra.  See docs/explore.md.
"""

from __future__ import annotations

from qarm_ctrl._lazy import attach

__getattr__, __dir__, __all__ = attach("qarm_ctrl.explore", {
    "Explorer": "app",
    "LinearViews": "compute",
    "ResponseViews": "compute",
    "linear_views": "compute",
    "response_views": "compute",
    "serve": "server",
})

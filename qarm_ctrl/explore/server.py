"""The explorer's local web server: one Bokeh server on 127.0.0.1 running Panel pages.

Every script, style sheet and font the page loads is served by this server from the
installed ``bokeh`` and ``panel`` wheels; nothing is fetched from the internet
(``tests/test_explore.py`` checks every resource the browser loads).
"""

from __future__ import annotations

import webbrowser
from collections.abc import Callable

from qarm_ctrl.design import Design

__all__ = ["serve", "make_server"]


def make_server(design: Design | None = None, *, port: int = 0, source: str | None = None):
    """A Bokeh server (not started) whose page is a fresh explorer per browser session.

    Parameters
    ----------
    design : Design, optional
        The design each session starts from (the paper's hover design by default).
    port : int
        TCP port on 127.0.0.1; 0 picks a free one (read it from ``server.port``).
    source : str, optional
        Where the design came from, shown on the page.

    Returns
    -------
    bokeh.server.server.Server
    """
    import panel as pn

    from qarm_ctrl.explore.app import Explorer

    if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
        raise ValueError(f"--port {port!r}: must be an integer in 0..65535 (0: a free port)")
    design = design if design is not None else Design.paper("hover")

    def page():
        return Explorer(design, source=source, defer=True).panel()

    try:
        return pn.serve({"/": page}, port=port, address="127.0.0.1", show=False,
                        start=False, title=f"qarm-ctrl explore: {design.name}",
                        websocket_origin=["127.0.0.1", "localhost"] if port == 0 else
                        [f"127.0.0.1:{port}", f"localhost:{port}"], threaded=False)
    except OSError as exc:
        raise ValueError(f"--port {port}: cannot listen on 127.0.0.1:{port} "
                         f"({exc.strerror or exc})") from None


def serve(design: Design | None = None, *, port: int = 0, open_browser: bool = True,
          source: str | None = None, announce: Callable[[str], None] = print) -> None:
    """Run the explorer until interrupted (Ctrl-C).

    Parameters
    ----------
    design : Design, optional
        The design to explore (the paper's hover design by default).
    port : int
        TCP port on 127.0.0.1; 0 (default) picks a free one.
    open_browser : bool
        Open the page in the default browser.
    source : str, optional
        Where the design came from, shown on the page.
    announce : callable(str)
        Called with the page's URL once the server listens.
    """
    from qarm_ctrl.explore.compute import is_periodic, linear_views

    design = design if design is not None else Design.paper("hover")
    if not is_periodic(design):
        # warm the caches; a periodic loop's exact margins (up to a minute) are computed
        # by the page, off its thread, so the URL is announced at once
        linear_views(design)
    server = make_server(design, port=port, source=source)
    url = f"http://127.0.0.1:{server.port}/"
    server.start()
    announce(url)
    if open_browser:
        server.io_loop.add_callback(lambda: webbrowser.open(url))
    try:
        server.io_loop.start()
    finally:
        server.stop()

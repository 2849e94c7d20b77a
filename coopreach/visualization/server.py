"""A meshcat server subprocess bound to 127.0.0.1 only, for the live viewer."""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import tempfile
import time

from ..exceptions import CoopreachError
from ._common import _meshcat

LOCALHOST = "127.0.0.1"

_SERVER_CODE = """
import os, sys, threading, time
from meshcat.servers.zmqserver import ZMQWebSocketBridge
host, parent = sys.argv[1], int(sys.argv[2])
def watch_parent():  # stop when the parent dies, however it dies (SIGKILL included)
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(0)
threading.Thread(target=watch_parent, daemon=True).start()
class LocalBridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address=host, **kw)
        return app
bridge = LocalBridge(host=host)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
bridge.run()
"""
"""meshcat's server with both sockets bound to ``host``: meshcat binds ZeroMQ to
127.0.0.1 but its web server (tornado ``listen(port)``) to every interface. It exits when
its parent process is gone (it checks every 0.5 s; PR_SET_PDEATHSIG would fire when the
*thread* that started it ends), so a killed viewer never leaves a server listening."""


class LocalServer:
    """A meshcat server subprocess that listens on 127.0.0.1 only.

    Attributes
    ----------
    zmq_url, web_url : str
        Where Python sends commands and where a browser opens the viewer.
    """

    def __init__(self, timeout: float = 20.0) -> None:
        _meshcat()
        self._log = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE, LOCALHOST, str(os.getpid())],
            stdout=subprocess.PIPE,
            stderr=self._log, stdin=subprocess.DEVNULL, start_new_session=True)
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        while len(urls) < 2 and time.monotonic() < deadline:
            line = self.process.stdout.readline().decode("utf-8").strip()  # type: ignore[union-attr]
            if not line and self.process.poll() is not None:
                break
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        if len(urls) < 2:
            self.close()
            self._log.seek(0)
            log = " | ".join(self._log.read().decode("utf-8", "replace").split("\n")[-6:])
            raise CoopreachError(f"the meshcat server did not start (waited up to {timeout:g} s); "
                                 f"its last output: {log.strip(' |')[-1000:]}")
        self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]
        atexit.register(self.close)

    def close(self) -> None:
        """Stop the server process (idempotent)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


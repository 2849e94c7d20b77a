"""``coopreach view`` stops its meshcat server however it is stopped: SIGTERM, SIGHUP, SIGKILL.

Each test starts the viewer in its own process group, waits until the replay is done (the
server then listens on 127.0.0.1), signals the viewer, and checks that within a few seconds
the viewer and every child are gone, their listening sockets are closed, and their ports
refuse connections (unless another program took them meanwhile). The process
group and the server (in a session of its own) are killed in a ``finally``.
"""

from __future__ import annotations

import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("meshcat")
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")]

GONE_WITHIN_S = 5.0
"""The viewer closes the server with SIGTERM and waits up to 5 s (LocalServer.close); a
server whose parent was killed notices within 0.5 s. 5 s leaves room on a loaded machine."""


def children_of(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc/*/stat)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def socket_inodes(pid: int) -> set[str]:
    """Inodes of the sockets ``pid`` holds open."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def listeners() -> dict[str, int]:
    """Every listening TCP socket of the machine: inode -> port (/proc/net/tcp, tcp6)."""
    found = {}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if Path(table).exists():
            for line in Path(table).read_text().splitlines()[1:]:
                cols = line.split()
                if cols[3] == "0A":  # LISTEN
                    found[cols[9]] = int(cols[1].rsplit(":", 1)[1], 16)
    return found


def accepts(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=1.0):
            return True
    except OSError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL],
                         ids=lambda s: signal.Signals(s).name)
def test_signalled_view_leaves_no_server(sig):
    proc = subprocess.Popen(
        [sys.executable, "-m", "coopreach", "view", "planar2-shared-base", "--t-final", "0.5"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    server: list[int] = []
    try:
        deadline = time.monotonic() + 90  # imports, a 0.5 s run, the server, the replay
        while True:
            line = lines.get(timeout=max(deadline - time.monotonic(), 0.01))
            if line.startswith("replayed in meshcat"):
                break
        server = children_of(proc.pid)
        assert server, "the viewer started no server"
        ours = {inode: port for inode, port in listeners().items()
                if any(inode in socket_inodes(pid) for pid in server)}
        ports = set(ours.values())
        assert ports and all(accepts(p) for p in ports)
        os.kill(proc.pid, sig)
        proc.wait(timeout=GONE_WITHIN_S)
        end = time.monotonic() + GONE_WITHIN_S
        # the processes and their listening sockets: the kernel tears a socket down as its
        # last holder exits, which under load can trail the process table by a few ms
        while ((any(running(pid) for pid in server) or set(ours) & set(listeners()))
               and time.monotonic() < end):
            time.sleep(0.05)
        assert not [pid for pid in server if running(pid)], "the meshcat server survived"
        assert not set(ours) & set(listeners()), "a server socket still listens"
        # Another program on this machine may take a freed port (meshcat starts at 7000):
        # a port nobody listens on must refuse connections.
        free = ports - set(listeners().values())
        assert not [p for p in free if accepts(p)], "a port still accepts connections"
        if sig != signal.SIGKILL:
            err = proc.stderr.read().strip().splitlines()
            assert proc.returncode == 128 + sig
            assert err == [f"coopreach view: stopped by {signal.Signals(sig).name}"]
    finally:
        for kill in (lambda: os.killpg(proc.pid, signal.SIGKILL),
                     *(lambda pid=pid: os.kill(pid, signal.SIGKILL) for pid in server)):
            try:
                kill()
            except ProcessLookupError:
                pass
        proc.wait(timeout=10)

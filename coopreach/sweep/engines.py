"""Where chunks run: a Dask cluster (:func:`connect`) or a local process pool.

``_executor`` picks the caller's executor, a Dask client's, or a local pool whose workers
start with one BLAS thread each (:data:`BLAS_THREAD_VARIABLES`), forked where that is safe
(``_start_method``).

The local pool leaves no orphan: each worker starts with ``_worker_init``, which on Linux asks
the kernel to SIGKILL it when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``, however
the parent dies, SIGKILL included), and everywhere starts a watchdog thread that kills it
once the sweep's process is gone: within :data:`WATCHDOG_PERIOD_S` (``os.getppid()``
changed) for a forked or spawned worker, where it is the fallback if prctl is missing or
fails; at once (a pidfd) for a worker of the fork server, whose parent is the fork server,
which lives on while its children hold its pipe: there the watchdog is what fires. On an
exception or interrupt in the parent (Ctrl-C, the SIGTERM that ``coopreach sweep`` turns
into one) the pool's workers are terminated before it returns.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import multiprocessing
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

from ..exceptions import OptionalDependencyError, SchedulerUnreachable, SweepError
from .lock import close_inherited

HANDSHAKE_MAX_BYTES = 1 << 20
"""A Dask server's first message (its handshake: versions, compression, pickle protocol) has
a few hundred bytes; a first frame header announcing more than this [bytes] is not Dask's."""


def _fix(scheduler: str) -> str:
    return (f"start one with `dask scheduler` (and `dask worker ADDRESS`), check the address "
            f"{scheduler!r}, or leave out --scheduler to use the local process pool")


def _probe(scheduler: str, timeout_s: float) -> None:
    """Refuse, within ``timeout_s``, a ``tcp://`` address where no Dask server speaks first.

    A Dask server sends its handshake as soon as it accepts a connection: an 8-byte frame
    header (the message's length, native byte order, as ``distributed.comm.tcp`` reads it),
    then the message. ``distributed.Client`` waits for that handshake without a time limit
    (a silent service holds it for as long as it keeps the connection open) and trusts the
    length (an HTTP server's first bytes ask for exabytes: a ``MemoryError``). An address
    where nothing accepts a connection, and other schemes (``tls://``, ``inproc://``, ...),
    are left to ``distributed``.
    """
    import socket
    import struct
    from urllib.parse import urlsplit

    text = scheduler if "://" in scheduler else f"tcp://{scheduler}"
    try:
        parts = urlsplit(text)
        host, port = parts.hostname, parts.port
    except ValueError:
        return  # distributed reports a malformed address itself
    if parts.scheme != "tcp" or not host or port is None:
        return
    deadline = time.monotonic() + timeout_s
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            head = b""
            while len(head) < 8:
                sock.settimeout(max(deadline - time.monotonic(), 1e-3))
                got = sock.recv(8 - len(head))
                if not got:
                    break
                head += got
    except TimeoutError:
        raise SchedulerUnreachable(
            f"no Dask scheduler answered at {scheduler!r} within {timeout_s:g} s (something "
            f"accepted the connection but sent nothing); {_fix(scheduler)}") from None
    except OSError:
        return  # nothing listens (yet): distributed retries until its timeout, and says so
    if len(head) < 8:
        raise SchedulerUnreachable(
            f"no Dask scheduler answered at {scheduler!r} (the service there closed the "
            f"connection after {len(head)} bytes); {_fix(scheduler)}")
    (length,) = struct.unpack("Q", head)
    if not 0 < length <= HANDSHAKE_MAX_BYTES:
        raise SchedulerUnreachable(
            f"no Dask scheduler answered at {scheduler!r}: the service there is not Dask (it "
            f"began with {head!r}); {_fix(scheduler)}")


def connect(scheduler: str, timeout_s: float = 5.0) -> Any:
    """Connect a ``distributed.Client`` to the Dask scheduler at ``scheduler``.

    ``scheduler`` is an address such as ``tcp://host:8786``. A ``tcp://`` address is probed
    first (:func:`_probe`): a service there that is not Dask (or says nothing) is refused
    within ``timeout_s``.

    Raises
    ------
    SchedulerUnreachable
        If no Dask scheduler answers within ``timeout_s`` seconds (nothing there, or another
        kind of service), or the address is malformed.
    OptionalDependencyError
        Without dask.distributed (``pip install coopreach[sweep]``).
    """
    try:
        import distributed
    except ImportError:
        raise OptionalDependencyError(
            "a Dask scheduler needs dask.distributed; pip install coopreach[sweep]") from None
    if not isinstance(scheduler, str):
        raise SchedulerUnreachable(f"a scheduler address is a str such as 'tcp://host:8786'; "
                                   f"received {scheduler!r} ({type(scheduler).__name__})")
    _probe(scheduler, timeout_s)
    try:
        return distributed.Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, ValueError, TypeError) as exc:
        raise SchedulerUnreachable(
            f"no Dask scheduler answered at {scheduler!r} within {timeout_s:g} s ({exc}); "
            f"{_fix(scheduler)}") from None
    except MemoryError:
        raise SchedulerUnreachable(
            f"no Dask scheduler answered at {scheduler!r} (the service there sent a message "
            f"header no Dask server sends); {_fix(scheduler)}") from None
    except Exception as exc:  # noqa: BLE001 - a service that is not Dask: any failure
        raise SchedulerUnreachable(
            f"no Dask scheduler answered at {scheduler!r} (the connection failed with "
            f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}); {_fix(scheduler)}"
        ) from None


def _dask_threads(client: Any) -> int:
    """Worker threads of the cluster now (at least 1: workers may join later)."""
    try:
        workers = client.scheduler_info().get("workers", {})
        return max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
    except Exception:  # noqa: BLE001 - a hint only
        return 1


def dask_summary(client: Any) -> str:
    """One line: the scheduler, its dashboard link and how many workers it has."""
    n = len(client.scheduler_info().get("workers", {}))
    wait = "; no workers yet: tasks wait for `dask worker ADDRESS`" if n == 0 else ""
    return (f"dask scheduler {client.scheduler.address} with {n} workers, dashboard "
            f"{client.dashboard_link}{wait}")


def local_workers(workers: int | None, n_chunks: int) -> int:
    """The processes of the local pool for ``n_chunks`` chunks.

    ``workers`` (None: one per core), at most one per chunk.

    Raises
    ------
    SweepError
        ``workers`` is not an integer >= 1.
    """
    n = workers or os.cpu_count() or 1
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SweepError(f"workers must be an integer >= 1; received {workers!r}")
    return min(n, max(n_chunks, 1))


def _local_pool(workers: int | None, n_chunks: int) -> cf.ProcessPoolExecutor:
    n = local_workers(workers, n_chunks)
    method = _start_method()
    ctx = multiprocessing.get_context(method)
    # Under forkserver the workers' parent is the fork server, not this process.
    return cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx,
                                  initializer=_worker_init,
                                  initargs=(os.getpid(), method != "forkserver"))


PR_SET_PDEATHSIG = 1
"""``prctl`` option of <linux/prctl.h>: the signal a process gets when its parent dies."""
WATCHDOG_PERIOD_S = 0.5
"""How often a worker's watchdog thread checks that the sweep's process is alive [s]."""


def _parent_death_signal() -> bool:
    """Ask Linux to SIGKILL this process when its parent dies; whether that took effect."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return True  # no /proc (macOS): kill(pid, 0) is all there is


def _watch(sweep: int, direct: bool) -> None:
    """Return once the sweep's process ``sweep`` is gone.

    A direct child polls ``os.getppid()``, which changes the moment its parent dies. A
    child of the fork server waits on a pidfd of the sweep's process (Linux), else polls it.
    """
    if direct:
        while os.getppid() == sweep:
            time.sleep(WATCHDOG_PERIOD_S)
        return
    try:
        fd = os.pidfd_open(sweep)
    except (AttributeError, OSError):  # no pidfd (not Linux >= 5.3), or already gone
        fd = None
    if fd is not None:
        select.select([fd], [], [])  # readable once the process has ended
        return
    while _pid_alive(sweep):
        time.sleep(WATCHDOG_PERIOD_S)


def _watchdog(sweep: int, direct: bool) -> None:
    _watch(sweep, direct)
    os.kill(os.getpid(), signal.SIGKILL)


def _start_watchdog(sweep: int, direct: bool) -> None:
    """Kill this process once the sweep's process ``sweep`` is gone (a daemon thread)."""
    threading.Thread(target=_watchdog, args=(sweep, direct), name="coopreach-parent-watchdog",
                     daemon=True).start()


def _worker_init(sweep: int, direct: bool) -> None:
    """Start of a local pool worker: die with the sweep; default SIGTERM; drop the lock.

    SIGINT is ignored: the parent ends the workers on Ctrl-C.

    ``sweep`` is the pid of the process that made the pool; ``direct`` whether it is this
    worker's parent (fork, spawn) rather than the fork server's.
    """
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None:  # not the handler `coopreach sweep` installed before forking
            signal.signal(sig, signal.SIG_DFL)
    # Ctrl-C reaches the whole process group: the parent stops the pool, the worker must not
    # die with a traceback of its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    close_inherited()
    _parent_death_signal()
    if direct and os.getppid() != sweep:  # the parent died before prctl took effect
        os.kill(os.getpid(), signal.SIGKILL)
    _start_watchdog(sweep, direct)


def _stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """End the workers now (they may be mid-chunk), then let the pool wind down.

    The workers are killed first and the pool's futures are left alone: its manager thread
    then finds the pool broken and fails every pending future itself. (Cancelling futures
    from outside first races with that in Python 3.11, whose manager then dies on an
    InvalidStateError.)
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(OSError, ValueError):
            p.kill()  # nothing to clean up in a worker: the parent writes every file
    deadline = time.monotonic() + 5.0  # SIGKILL ends a process within milliseconds
    for p in procs:
        with contextlib.suppress(OSError, ValueError, AssertionError):
            p.join(timeout=max(deadline - time.monotonic(), 0.0))
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    if manager is not None:
        manager.join(timeout=5.0)


def _start_method() -> str:
    """``fork`` from a single-threaded process on Linux, else ``forkserver`` (or ``spawn``).

    A forked worker inherits the imported modules (fast start, and a script needs no
    ``if __name__ == "__main__"`` guard); forking a process that runs other threads (a Jupyter
    kernel, a Dask client) can deadlock, so those start workers from a fresh interpreter,
    which re-imports the main module: guard scripts there.
    """
    methods = multiprocessing.get_all_start_methods()
    if sys.platform.startswith("linux") and "fork" in methods and threading.active_count() == 1:
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


@contextlib.contextmanager
def _executor(executor: cf.Executor | None, workers: int | None, scheduler: str | None,
              n_chunks: int) -> Iterator[tuple[cf.Executor, str, int]]:
    """Yield the executor, a note to show (the Dask dashboard link) and its threads.

    The threads are a Dask cluster's worker threads (to size tasks of several chunks); 0
    for a local pool or the caller's executor (one chunk per task).
    """
    if executor is not None:
        yield executor, "", 0  # the caller's: never shut down here
        return
    if scheduler is not None:
        client = connect(scheduler)
        note = dask_summary(client)
        try:
            yield client.get_executor(pure=False), note, _dask_threads(client)
        finally:
            client.close()
        return
    with _single_threaded_blas():
        pool = _local_pool(workers, n_chunks)
        try:
            yield pool, "", 0
        except BaseException:
            _stop_pool(pool)
            raise
        pool.shutdown(wait=True)


BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
"""Set to 1 for the local pool's workers, as Dask's nanny does for its workers
(``distributed.nanny.pre-spawn-environ``): on 2 cores, two fresh workers whose OpenBLAS each
spun two threads took 0.34 s per 10 s run of the seed 000 pair, against 0.21 s with one."""


@contextlib.contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """While the pool starts its workers: one BLAS thread each, unless the user chose."""
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARIABLES}
    for k in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

"""Starting the rerun viewer so that it listens on loopback only.

rerun's own ``spawn()`` starts ``rerun --port 9876``, whose gRPC server binds every
interface (the viewer's default ``--bind`` is 0.0.0.0): anyone on the network could then
stream into the viewer or read what it holds. ``irmarl replay`` and
``irmarl train --rerun spawn`` start the viewer with :func:`viewer_command` instead,
which binds it to 127.0.0.1.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from typing import Sequence

LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 9876  # rerun's, so a viewer the user started with plain `rerun` is found
READY_TIMEOUT = 20.0  # s for a spawned viewer to start listening


def viewer_command(path: str | None = None, *, port: int | None = None, extra_args: Sequence[str] = ()) -> list[str]:
    """The rerun viewer (on ``path``, an .rrd, if given), its local gRPC server on loopback only."""
    exe = shutil.which("rerun")
    cmd = [*([exe] if exe else [sys.executable, "-m", "rerun"]), "--bind", LOOPBACK]
    if port is not None:
        cmd += ["--port", str(port)]
    return cmd + list(extra_args) + ([path] if path is not None else [])


def grpc_url(port: int) -> str:
    return f"rerun+http://{LOOPBACK}:{port}/proxy"


def _listening(port: int) -> bool:
    try:
        with socket.create_connection((LOOPBACK, port), timeout=0.2):
            return True
    except OSError:
        return False


def spawn_viewer(port: int = DEFAULT_PORT, extra_args: Sequence[str] = (), timeout: float = READY_TIMEOUT) -> tuple[str, subprocess.Popen | None]:
    """A viewer listening on 127.0.0.1:``port``: the one already there, or a new detached one (it
    outlives this process, as rerun's spawn does). Returns its gRPC url and the new process (None
    when one was already listening); raises RuntimeError if it exits or never starts listening."""
    if _listening(port):
        return grpc_url(port), None
    proc = subprocess.Popen(viewer_command(port=port, extra_args=extra_args), stdout=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + timeout
    while not _listening(port):
        if proc.poll() is not None:
            raise RuntimeError(f"rerun viewer: exited with code {proc.returncode} before listening on "
                               f"{LOOPBACK}:{port} (is there a display?)")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)  # its own session: the `rerun` wrapper and the viewer
            raise RuntimeError(f"rerun viewer: not listening on {LOOPBACK}:{port} after {timeout} s")
        time.sleep(0.05)
    return grpc_url(port), proc

"""Run ``python -m ferlctl`` in a forked child of a warm process: the same process boundary as a fresh
interpreter (its own pid, exit code, stdout, stderr, cwd and environment, atexit and signal handling as
Python sets them up), without paying the import of torch and its companions on every one of the suite's
hundreds of calls.

The warm process (``python -m tests.zygote SOCKET``) imports the libraries only, never runs a tensor
operation (an OpenMP pool does not survive a fork), and serves one Unix-socket connection per call: it
forks a minder that forks the command's process, waits for it and sends back its exit status, so calls
may run concurrently. ``FERLCTL_TEST_FRESH=1`` runs every call in a fresh interpreter instead.
"""

from __future__ import annotations

import json
import os
import random
import runpy
import select
import socket
import sys
from pathlib import Path
from typing import Any

#: Imported once in the warm process: what nearly every command imports (ferlctl's own modules are left
#: to each call, so no ferlctl code runs before the command's own process starts).
PRELOAD = (
    "numpy",
    "torch",
    "pyarrow.parquet",
    "pytorch_kinematics",
    "safetensors.torch",
    "scipy.optimize",
    "yaml",
    "rich.console",
    "typer",
    "ferlctl.cli.app",
)


def serve(address: str) -> dict[str, Any]:
    """Accept calls until stdin closes; in the command's process, return its request."""
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(address)
    listener.listen(16)
    print("ready", flush=True)
    while True:
        readable, _, _ = select.select([listener, sys.stdin], [], [])
        if sys.stdin in readable:  # the test process ended: its end of the pipe closed
            os._exit(0)
        connection, _ = listener.accept()
        _reap()
        if os.fork() == 0:
            listener.close()
            return _mind(connection)
        connection.close()


def _mind(connection: socket.socket) -> dict[str, Any]:
    """In the minder: fork the command's process, wait for it and report its exit status."""
    request = json.loads(_receive(connection))
    pid = os.fork()
    if pid == 0:
        connection.close()
        return request
    _, status = os.waitpid(pid, 0)
    connection.sendall(json.dumps({"code": os.waitstatus_to_exitcode(status)}).encode())
    connection.close()
    os._exit(0)


def _reap() -> None:
    """Collect finished minders."""
    try:
        while os.waitpid(-1, os.WNOHANG)[0]:
            pass
    except ChildProcessError:
        pass


def _receive(connection: socket.socket) -> bytes:
    chunks = []
    while chunk := connection.recv(1 << 16):
        chunks.append(chunk)
    return b"".join(chunks)


def become(request: dict[str, Any]) -> None:
    """Turn this forked process into ``python -m ferlctl ARGS`` as a fresh interpreter would start it."""
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    stdin = os.open(os.devnull, os.O_RDONLY)
    os.dup2(stdin, 0)
    for fd, path in ((1, request["stdout"]), (2, request["stderr"])):
        target = os.open(path, os.O_WRONLY | os.O_TRUNC)
        os.dup2(target, fd)
        os.close(target)
    os.close(stdin)
    random.seed()  # a fresh interpreter seeds from the OS; numpy's legacy global generator too
    sys.modules["numpy"].random.seed()
    sys.path[0] = request["cwd"]
    sys.argv = ["-m", *request["args"]]
    runpy.run_module("ferlctl", run_name="__main__", alter_sys=True)


class Zygote:
    """The warm process of one test process, started on first use and ended with it."""

    def __init__(self, directory: Path, env: dict[str, str], root: Path) -> None:
        import subprocess

        self.address = str(directory / "zygote.sock")
        self.directory = directory
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tests.zygote", self.address],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=root,
            env=env,
        )
        assert self.process.stdout is not None
        if self.process.stdout.readline().strip() != "ready":
            msg = "the warm ferlctl process did not start"
            raise RuntimeError(msg)
        self.calls = 0

    def run(self, args: list[str], cwd: Path, env: dict[str, str]) -> tuple[int, str, str]:
        """Run one call; its exit code, stdout and stderr."""
        self.calls += 1
        out, err = (self.directory / f"{self.calls}.{name}" for name in ("out", "err"))
        out.touch()
        err.touch()
        request = {"args": args, "cwd": str(cwd), "env": env, "stdout": str(out), "stderr": str(err)}
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as connection:
            connection.connect(self.address)
            connection.sendall(json.dumps(request).encode())
            connection.shutdown(socket.SHUT_WR)
            code = json.loads(_receive(connection))["code"]
        texts = out.read_text(errors="replace"), err.read_text(errors="replace")
        out.unlink()
        err.unlink()
        return code, *texts

    def close(self) -> None:
        self.process.kill()
        self.process.wait()


def main() -> None:
    """The warm process: preload, then serve; a served call runs ferlctl here and exits as it does."""
    import importlib

    for name in PRELOAD:
        importlib.import_module(name)
    become(serve(sys.argv[1]))


if __name__ == "__main__":
    main()

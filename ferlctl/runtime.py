"""Process-wide settings: torch threads and worker processes, and how outputs are replaced among processes.

Worker processes are forked (Linux only): a child starts with the parent's imported modules and
inputs in its memory, so nothing is re-imported and no input crosses a process boundary; what a
child sends back is raw bytes (see :func:`run_forked`), never a pickle.

Outputs are replaced under an exclusive ``flock`` on their folder (the open directory itself, so no lock
file is left beside the user's outputs), held only for the short claim and the final check and rename;
an existing output is renamed aside before the new one moves in and deleted after, so at every instant
one complete output is in place, and the next run restores or clears what a killed writer left.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import os
import select
import shutil
import signal
import sys
import threading
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from ferlctl import errors
from ferlctl.errors import FerlError, UsageError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence

#: Whether worker processes can be forked here (macOS forbids fork after some system libraries, Windows has none).
CAN_FORK = sys.platform.startswith("linux")
_workers = 1


def cores() -> int:
    """CPU cores this process may run on (its affinity mask, as under Slurm or taskset), at least 1."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


#: glibc's mallopt parameters, and the values: blocks under 32 MiB (its largest) come from the heap, and
#: up to 1 GiB freed at the heap's top stays with the process.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_BELOW, _TRIM_ABOVE = 32 << 20, 1 << 30


def keep_freed_memory() -> bool:
    """Let glibc's malloc reuse the memory of freed tensors rather than map fresh pages for every large one.

    A planner's iteration allocates and frees tensors of 1-12 MB; by default each is mapped anew and
    faulted in page by page (100 planned pairs: 2.4 s instead of 2.8 s). Returns whether it applied
    (glibc only; elsewhere nothing changes).
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_BELOW)) and bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_ABOVE))


def set_threads(threads: int) -> int:
    """Set torch's intra- and inter-op threads; returns the count for provenance."""
    import torch

    if threads < 1 or threads > (os.cpu_count() or 1) * 4:
        msg = f"choose between 1 and {(os.cpu_count() or 1) * 4}"
        raise UsageError(msg, parameter="threads", value=threads)
    torch.set_num_threads(threads)
    return threads


def set_workers(count: int) -> int:
    """Set how many worker processes an ensemble's training may use (1: in this process); returns it."""
    global _workers  # noqa: PLW0603 -- a process-wide setting, like torch's thread count
    if count < 1 or count > cores() * 4:
        raise UsageError(f"choose between 1 and {cores() * 4}", parameter="jobs", value=count)
    if count > 1 and not CAN_FORK:
        raise UsageError("worker processes need Linux (fork); use 1", parameter="jobs", value=count)
    _workers = count
    return count


def workers() -> int:
    """The worker processes set by :func:`set_workers` (1 unless a command chose more)."""
    return _workers


def ensemble_compute(threads: int | None, jobs: int | None, members: int) -> tuple[int, int]:
    """(worker processes, torch threads each) for training ``members`` networks, as measured fastest here.

    By default one process per core for ensembles of 4 or more, each with one torch thread (members are
    independent, so two processes ran 10 seeds 1.6-1.8x faster than one; two torch threads in one process
    1.16x, and far slower when the cores are shared), else one process and one thread. A thread count given
    alone keeps its old meaning, one process with that many threads, so batches that pass one thread per
    job do not oversubscribe the machine.
    """
    if jobs is not None and jobs > 1 and threads is not None and threads > 1:
        msg = "worker processes use one torch thread each; give `jobs` or `threads`, not both"
        raise UsageError(msg, parameter="threads", value=threads)
    if jobs is None:
        jobs = min(cores(), members) if threads is None and members >= 4 and CAN_FORK else 1
    if threads is None:
        threads = 1 if jobs > 1 or members < 4 or CAN_FORK else min(2, cores())
    return jobs, threads


def memory() -> int:
    """Bytes of memory this process could ever have: the machine's physical memory, or its cgroup's limit
    (a container, a Slurm job) when that is lower."""
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    with contextlib.suppress(OSError, ValueError):
        total = min(total, int(Path("/sys/fs/cgroup/memory.max").read_text().strip()))  # "max": no limit
    return total


def ensure_fits(count: int, per_item: int, what: str, *, parameter: str, value: object = None) -> None:
    """Refuse, before anything is allocated, ``count`` items of ``per_item`` bytes each that cannot fit in
    :func:`memory`; ``what`` names the items ("test states"); ``parameter`` (and ``value``, when not ``count``)
    the option the user would change. An absurd size is one line at once, not minutes
    of work and an out-of-memory kill."""
    have = memory()
    if count * per_item > have:
        msg = (
            f"{count:,} {what} need {count * per_item / 1e9:,.1f} GB; "
            f"at most {have // per_item:,} fit in the memory this machine has ({have / 1e9:,.1f} GB)"
        )
        raise UsageError(msg, parameter=parameter, value=count if value is None else value)


def run_forked(
    tasks: Sequence[Callable[[Callable[[], None]], bytes]],
    on_tick: Callable[[int], None],
    describe: Callable[[int], str],
) -> list[bytes]:
    """Run every task in a forked child, in parallel; returns their results in order.

    A task gets a ``tick`` function (one unit of progress, reported to ``on_tick(task)`` as it happens)
    and returns bytes. Protocol on each child's pipe: one byte ``.`` per tick, then ``R`` and the result,
    or ``E``, the error class name, a newline and the message. A child that raised, or died without a
    result (killed, out of memory), makes this raise one :class:`FerlError` naming it (``describe(task)``);
    the other children are then killed. Children share the parent's memory copy-on-write and leave with
    ``os._exit`` (no atexit handlers, no flushing of the parent's streams).
    """
    children: dict[int, tuple[int, int]] = {}  # read fd -> (task, pid)
    buffers: dict[int, bytearray] = {}
    parent = os.getpid()
    lifeline, held = os.pipe()  # the parent alone keeps ``held`` open: its end is the parent's death
    try:
        for task, work in enumerate(tasks):
            read_fd, write_fd = os.pipe()
            # Ctrl-C and SIGTERM wait until the child has its own dispositions: a signal raised in it before
            # would unwind the parent's stack there (this cleanup, then a second error line)
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOPS)
            pid = os.fork()
            if pid == 0:  # the child: never returns
                os.close(read_fd)
                os.close(held)
                _die_with(parent, lifeline)
                _child(work, write_fd, mask)
            children[read_fd] = (task, pid)  # known to the cleanup before a signal can arrive
            buffers[read_fd] = bytearray()
            os.close(write_fd)
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        results: dict[int, bytes] = {}
        open_fds = set(children)
        while open_fds:
            ready, _, _ = select.select(list(open_fds), [], [])
            for fd in ready:
                chunk = os.read(fd, 1 << 16)
                task = children[fd][0]
                if chunk:
                    buffer = buffers[fd]
                    if buffer:  # past the ticks: the result streams in
                        buffer += chunk
                        continue
                    ticks = len(chunk) - len(chunk.lstrip(b"."))
                    for _ in range(ticks):
                        on_tick(task)
                    buffer += chunk[ticks:]
                    continue
                pid, children[fd] = children[fd][1], (task, 0)  # first: a signal from here on must not make
                open_fds.discard(fd)  # the cleanup below close its pipe again or wait for it once it is reaped
                os.close(fd)
                _, status = os.waitpid(pid, 0)
                results[task] = _outcome(bytes(buffers[fd]), status, describe(task))
        return [results[task] for task in range(len(tasks))]
    finally:
        for fd, (_, pid) in children.items():
            if pid:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                os.close(fd)
        os.close(lifeline)
        os.close(held)


def _die_with(parent: int, lifeline: int) -> None:
    """Make this forked child die with ``parent``, however the parent ends (SIGKILL included): a worker never
    outlives the run it works for. Linux: the kernel sends SIGKILL when the parent exits (``PR_SET_PDEATHSIG``),
    and a parent gone before that was set is seen at once (the child was re-parented). Elsewhere, or where
    prctl is refused: a thread waits on ``lifeline``, whose other end only the parent holds, and ends the child
    when it reads end-of-file."""
    if _parent_death_signal():
        os.close(lifeline)
    else:
        threading.Thread(target=_await_eof, args=(lifeline,), daemon=True).start()
    if os.getppid() != parent:  # the parent died between fork and here
        os._exit(1)


def _parent_death_signal() -> bool:
    """Ask Linux to SIGKILL this process when its parent exits; False where that cannot be asked."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


#: The signals that stop a run: the parent reports them, its forked children just end.
_STOPS = {signal.SIGINT, signal.SIGTERM}

#: ``prctl`` option (linux/prctl.h): the signal a process gets when its parent dies.
_PR_SET_PDEATHSIG = 1


def _await_eof(fd: int) -> NoReturn:
    """Block until ``fd`` reads end-of-file (every writer gone: the parent died), then end the process."""
    while os.read(fd, 1):
        pass
    os._exit(1)


def _child(work: Callable[[Callable[[], None]], bytes], fd: int, mask: set[int | signal.Signals]) -> NoReturn:
    """A forked child's whole life: run the task, write ticks and the outcome to ``fd``, leave. It starts with
    :data:`_STOPS` blocked and unblocks them (``mask``: the parent's) once they end it without a word."""
    code = 0
    for signum in _STOPS:  # the parent reports a signal and reaps the children;
        if signal.getsignal(signum) is not signal.SIG_IGN:  # one ignored since the run began stays ignored
            signal.signal(signum, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    # Fresh stdio objects: a parent thread (a progress bar) may have held the old ones' locks at fork time.
    sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115 -- lives as long as the child
    sys.stderr = open(2, "w", closefd=False)  # noqa: SIM115
    try:
        result = b"R" + work(lambda: _write(fd, b"."))
    except FerlError as err:
        result = f"E{type(err).__name__}\n{err}".encode()
    except BaseException as err:  # reported to the parent, which raises
        traceback.print_exc()
        result = f"E\n{type(err).__name__}: {err}".encode()
        code = 1
    try:
        _write(fd, result)
    except OSError:
        code = 1
    os._exit(code)


def _write(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _outcome(message: bytes, status: int, name: str) -> bytes:
    """A child's result, or the one-line error of its failure."""
    if message[:1] == b"R" and os.waitstatus_to_exitcode(status) == 0:
        return message[1:]
    if message[:1] == b"E":
        kind, _, text = message[1:].decode(errors="replace").partition("\n")
        error = getattr(errors, kind, None)
        if isinstance(error, type) and issubclass(error, FerlError):
            raise error(text)
        raise FerlError(f"{name} failed: {text}")
    code = os.waitstatus_to_exitcode(status)
    how = f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
    raise FerlError(f"{name} died before finishing ({how})")


# --- replacing outputs: a lock per folder, the old output set aside until the new one is in place ---

#: Marker in the names of ferlctl's temporaries (``.<name>.ferlctl-<pid>-<random>.tmp``) and of an old
#: output set aside while its replacement moves in (``.<name>.ferlctl-<pid>.aside``).
TMP_MARK = ".ferlctl-"
_held: set[Path] = set()


def temporary_prefix(target: Path) -> str:
    """The name prefix of this process's temporaries for ``target``."""
    return f".{target.name}{TMP_MARK}{os.getpid()}-"


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``folder`` (re-entrant within this process); on a filesystem that
    refuses locks (some network mounts) the block runs unlocked, as ferlctl always did there."""
    key = Path(os.path.realpath(folder))
    if key in _held:
        yield
        return
    fd = os.open(key, os.O_RDONLY | os.O_DIRECTORY)
    try:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_EX)
        _held.add(key)
        yield
    finally:
        _held.discard(key)
        os.close(fd)  # releases the lock


def replace(staged: Path, target: Path) -> Path | None:
    """Move ``staged`` to ``target`` (call under :func:`folder_lock`); returns the old output set aside,
    for the caller to delete, when one had to be (a folder, or a file replaced by a folder)."""
    if os.path.lexists(target) and (staged.is_dir() or (target.is_dir() and not target.is_symlink())):
        aside = target.with_name(f".{target.name}{TMP_MARK}{os.getpid()}.aside")
        os.rename(target, aside)
        os.rename(staged, target)
        return aside
    os.replace(staged, target)  # a file over a file (or nothing): atomic by itself
    return None


def remove(path: Path) -> None:
    """Delete a file, link or folder tree (missing is fine)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clear_leftovers(target: Path) -> list[Path]:
    """What killed ferlctl runs left of ``target`` (call under :func:`folder_lock`): temporaries are removed,
    and an old output set aside is put back if nothing replaced it, else removed. Returns the paths handled."""
    handled: list[Path] = []
    prefix = f".{target.name}{TMP_MARK}"
    if not target.parent.is_dir():
        return handled
    for leftover in sorted(target.parent.iterdir()):
        name = leftover.name
        if not name.startswith(prefix) or not name.endswith((".tmp", ".aside")):
            continue
        pid_text = name[len(prefix) :].split("-", 1)[0].removesuffix(".aside")
        if not pid_text.isdigit() or _alive(int(pid_text)):
            continue
        if name.endswith(".aside") and not os.path.lexists(target):
            os.rename(leftover, target)  # the writer died between its two renames: the old output returns
        else:
            remove(leftover)
        handled.append(leftover)
    return handled

"""Fly the truth in a forked child while this process prepares the stages that follow.

JSBSim's stepping holds the GIL, so nothing else in the process runs while it flies; yet a cold
process spends about a second importing the analysis code and loading numba's kernel caches
before its first covariance step.  :func:`fly_aside` forks (before any thread exists), the child
flies the truth with the very code :func:`pipeline.flight.truth.make_truth` runs and writes
``truth.npz`` atomically, and the parent runs ``meanwhile`` (the warm-up) on the other core, then
reads the record back (the same arrays, bit for bit: ``.npz`` is lossless).

The child draws the progress bar, dies with its parent (it checks at every progress call), and
reports a :class:`~pipeline.usererror.UserError` (or any failure) back through a pipe, where the
parent raises it as if it had flown itself.  Where ``fork`` is unavailable, or threads already
run, the truth is flown here and ``meanwhile`` runs after it.
"""
from __future__ import annotations

import os
import pickle
import sys
import threading
from pathlib import Path
from typing import Callable


def can_fork() -> bool:
    return hasattr(os, "fork") and threading.active_count() == 1


def fly_aside(scn, path: Path, progress: Callable | None = None, close: Callable | None = None,
              meanwhile: Callable[[], None] | None = None):
    """The truth record of ``scn``, also written to ``path``.  ``progress(t_s, segment)`` and
    ``close(traj)`` drive the progress display (in the process that flies)."""
    from pipeline.flight import trajectory
    from pipeline.flight.truth import make_truth

    if not can_fork():
        traj = make_truth(scn, progress=progress)
        traj.save(path)
        if close is not None:
            close(traj)
        _quietly(meanwhile)
        return traj
    sys.stdout.flush()
    sys.stderr.flush()
    r, w = os.pipe()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # the child: fly, save, report, and never return into the parent's code
        try:
            os.close(r)
            _child(scn, path, progress, close, parent, w)
        finally:
            os._exit(0)
    os.close(w)
    try:
        _quietly(meanwhile)
        with os.fdopen(r, "rb") as fh:
            data = fh.read()
        os.waitpid(pid, 0)
    except BaseException:  # Ctrl-C or any failure here: the child must not outlive the run
        _kill(pid)
        raise
    if not data:
        raise RuntimeError(f"the truth flight process {pid} died without a word")
    kind, exc = pickle.loads(data)
    if kind != "ok":
        raise exc
    return trajectory.load(path)


def _child(scn, path: Path, progress, close, parent: int, w: int) -> None:
    from pipeline.flight.truth import make_truth

    def orphaned() -> bool:
        return os.getppid() != parent  # the run was killed: do not finish its files

    def prog(t, seg):
        if orphaned():
            os._exit(1)
        if progress is not None:
            progress(t, seg)

    try:
        traj = make_truth(scn, progress=prog)
        if orphaned():
            os._exit(1)
        traj.save(path)
        if close is not None:
            close(traj)
        msg = ("ok", None)
    except BaseException as exc:  # noqa: BLE001 - handed to the parent, which raises it
        msg = ("error", exc)
    try:
        data = pickle.dumps(msg)
    except Exception:  # noqa: BLE001 - an exception that does not pickle
        data = pickle.dumps(("error", RuntimeError(f"{type(msg[1]).__name__}: {msg[1]}")))
    try:
        with os.fdopen(w, "wb") as fh:
            fh.write(data)
    except OSError:  # the parent is gone
        os._exit(1)


def _quietly(fn) -> None:
    """Warm-up is an optimisation: its failures are left to the stages themselves."""
    if fn is None:
        return
    try:
        fn()
    except Exception:  # noqa: BLE001
        pass


def _kill(pid: int) -> None:
    import signal

    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass

"""Run a campaign: every planned run on a local process pool, or on a Dask distributed cluster.

* Local (default): :class:`concurrent.futures.ProcessPoolExecutor` with ``--workers N`` processes
  (default: the number of CPUs).  Workers die with the coordinating process (Linux
  ``PR_SET_PDEATHSIG``), so a killed campaign leaves no orphan still writing run directories.
* Cluster: ``--scheduler tcp://HOST:PORT`` hands the same tasks to a running Dask scheduler
  (``dask scheduler`` + ``dask worker`` processes, or one started by dask-jobqueue on SLURM/PBS —
  see ``docs/campaigns.md``).  Workers must import the same ``pipeline`` and see the campaign
  directory at the same path (shared filesystem): they write the run directories themselves.

Only this coordinating process writes the ledger.  A run is handed to a worker as a picklable
:class:`~pipeline.campaign.spec.Task`; :func:`execute_task` runs
:func:`pipeline.runner.run_scenario` into the task's run directory and returns the run's
``metrics.json``, artifacts and timings, or the error of a failed run (a failing run never stops
the campaign).
"""
from __future__ import annotations

import collections
import concurrent.futures as cf
import json
import multiprocessing
import os
import re
import shutil
import socket
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.campaign import spec
from pipeline.campaign.ledger import Ledger
from pipeline.campaign.summary import write_csv, write_parquet
from pipeline.progress import Progress
from pipeline.rundir import atomic_write_json, atomic_write_text, is_complete, read_manifest
from pipeline.usererror import UserError

_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.\-]+):\d{1,5}$")


# ---------------------------------------------------------------------------------------------
# The worker side
# ---------------------------------------------------------------------------------------------
def execute_task(task: spec.Task, expected_code: str | None = None) -> dict:
    """Run one task (in a worker process).  Never raises for a failing run: returns
    ``{"status": "done"|"failed", "metrics", "artifacts", "stages", "error", "traceback",
    "started_at", "finished_at", "wall_s", "worker"}``."""
    t0 = time.time()
    base = {"started_at": t0, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        if expected_code is not None:
            here = spec.code_version()
            if here != expected_code:
                raise RuntimeError(f"worker runs code version {here}, the campaign {expected_code}")
        from pipeline.runner import run_scenario

        run_dir = Path(task.run_dir)
        if run_dir.exists():
            # left by an interrupted or failed attempt (the ledger did not record it done): start
            # clean, so no stale artifact or temporary file of that attempt survives in this run
            shutil.rmtree(run_dir)
        run_scenario(task.scenario, run_dir, quiet=True,
                     argv=["inspipe", "campaign", f"run {task.name}"])
        manifest = read_manifest(run_dir)
        metrics = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
        t1 = time.time()
        return {**base, "status": "done", "metrics": metrics, "artifacts": manifest.get("artifacts", []),
                "stages": manifest.get("stages", {}), "finished_at": t1, "wall_s": t1 - t0}
    except Exception as exc:  # noqa: BLE001 - a failing run is recorded, not raised
        t1 = time.time()
        msg = " ".join(str(exc).split()) or type(exc).__name__
        return {**base, "status": "failed", "error": f"{type(exc).__name__}: {msg}"[:2000],
                "traceback": traceback.format_exc(), "finished_at": t1, "wall_s": t1 - t0}


def _local_worker_init(parent_pid: int) -> None:
    """Die with the coordinating process (Linux), so kill -9 of a campaign leaves no orphans; on
    Ctrl-C (SIGINT to the whole process group) leave quietly: the coordinator reports it."""
    import signal

    signal.signal(signal.SIGINT, lambda *_: os._exit(130))
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent_pid:  # the parent died before prctl took effect
            os._exit(1)
    except (OSError, AttributeError):
        pass


# ---------------------------------------------------------------------------------------------
# Executors: the same submit/wait interface over a process pool and a Dask client
# ---------------------------------------------------------------------------------------------
class LocalPool:
    """A process pool on this machine (``fork`` where available: workers start in milliseconds
    with the coordinator's modules already imported)."""

    def __init__(self, workers: int | None):
        self.workers = workers or os.cpu_count() or 1
        methods = multiprocessing.get_all_start_methods()
        self._ctx = multiprocessing.get_context("fork" if "fork" in methods else None)
        self._ex = self._new()
        self.description = f"local process pool, {self.workers} worker(s)"

    @property
    def slots(self) -> int:
        return self.workers

    def _new(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=_local_worker_init,
                                      initargs=(os.getpid(),))

    def submit(self, task, code):
        try:
            return self._ex.submit(execute_task, task, code)
        except cf.process.BrokenProcessPool:
            self._ex.shutdown(wait=False, cancel_futures=True)
            self._ex = self._new()
            return self._ex.submit(execute_task, task, code)

    def wait(self, futures):
        done, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)
        return done

    def result(self, fut) -> dict:
        try:
            return fut.result()
        except cf.process.BrokenProcessPool as exc:
            return {"status": "failed", "traceback": "",
                    "error": f"worker process died (this run or one running beside it crashed it: {exc})"}

    def close(self, cancel: bool = False) -> None:
        """``cancel``: drop queued runs and stop the running ones now (interrupted campaign)."""
        if self._ex is None:
            return
        if cancel:
            # ProcessPoolExecutor has no public way to stop busy workers before Python 3.14
            # (terminate_workers); without it the interpreter's exit would wait for their runs
            procs = list(getattr(self._ex, "_processes", {}).values())
            self._ex.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                p.terminate()
            for p in procs:
                p.join(timeout=10)
        else:
            self._ex.shutdown(wait=True)
        self._ex = None


class DaskPool:
    """The tasks go to a running Dask distributed scheduler."""

    def __init__(self, address: str, connect_timeout_s: float = 10.0, worker_wait_s: float = 30.0):
        if not _ADDRESS.match(address):
            raise UserError(f"expected tcp://HOST:PORT (or tls://HOST:PORT), got {address!r}", "--scheduler")
        try:
            import distributed
        except ImportError:
            raise UserError("needs dask.distributed: pip install 'ins-error-pipeline[campaign]'",
                            "--scheduler") from None
        self._distributed = distributed
        try:
            self.client = distributed.Client(address, timeout=f"{connect_timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise UserError(f"cannot reach the Dask scheduler at {address} ({type(exc).__name__}: "
                            f"{' '.join(str(exc).split())[:200]})", "--scheduler") from None
        try:
            self.client.wait_for_workers(1, timeout=worker_wait_s)
        except (TimeoutError, OSError):
            self.client.close()
            raise UserError(f"the Dask scheduler at {address} has no workers (waited {worker_wait_s:g} s)",
                            "--scheduler") from None
        threads = sum(self.client.nthreads().values())
        self.slots = max(1, 2 * threads)  # keep every worker thread fed
        self.description = f"Dask scheduler {address}, {len(self.client.nthreads())} worker(s), {threads} thread(s)"
        self._attempt = collections.Counter()

    def submit(self, task, code):
        self._attempt[task.run_id] += 1
        return self.client.submit(execute_task, task, code, pure=False,
                                  key=f"inspipe-run-{task.run_id}-{self._attempt[task.run_id]}-{os.getpid()}")

    def wait(self, futures):
        with self.client.as_current():
            return self._distributed.wait(futures, return_when="FIRST_COMPLETED").done

    def result(self, fut) -> dict:
        try:
            return fut.result()
        except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: record it as this run's failure
            return {"status": "failed", "traceback": traceback.format_exc(),
                    "error": f"{type(exc).__name__} on the cluster: {' '.join(str(exc).split())[:500]}"}

    def close(self, cancel: bool = False) -> None:
        if self.client.status not in ("closed", "closing"):
            self.client.close()


def open_pool(workers: int | None = None, scheduler: str | None = None, connect_timeout_s: float = 10.0):
    if workers is not None and workers < 1:
        raise UserError(f"expected at least 1 worker, got {workers}", "--workers")
    if scheduler:
        return DaskPool(scheduler, connect_timeout_s)
    return LocalPool(workers)


# ---------------------------------------------------------------------------------------------
# The campaign loop
# ---------------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """What a campaign invocation did.  ``failed``: ``[(run name, error)]``."""

    campaign_dir: Path
    executor: str
    n_runs: int
    skipped: list = field(default_factory=list)
    done: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    summary_csv: Path | None = None
    summary_parquet: Path | None = None
    report: str = ""
    report_ok: bool = True
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed and self.report_ok


class _Lock:
    """One campaign at a time per directory (released by the OS if the process is killed)."""

    def __init__(self, directory: Path):
        self.path = directory / ".campaign.lock"

    def __enter__(self):
        import fcntl

        self.fh = open(self.path, "w")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.close()
            raise UserError("another campaign is running in this directory", str(self.path.parent)) from None
        return self

    def __exit__(self, *exc):
        self.fh.close()


def run_campaign(camp: spec.Campaign, out_dir: str | os.PathLike | None = None, workers: int | None = None,
                 scheduler: str | None = None, progress: bool = True, stream=None,
                 connect_timeout_s: float = 10.0) -> Outcome:
    """Plan (validate everything), connect, then run every unfinished run of ``camp``.

    Runs already ``done`` in the campaign directory's ledger with a complete run directory are
    skipped; failed and unfinished ones are run again.  Writes ``ledger.sqlite``,
    ``summary.csv`` (+ ``summary.parquet``) and, when available, the campaign report."""
    t_start = time.perf_counter()
    out = Path(out_dir or camp.out_dir).resolve()
    if out.exists() and not out.is_dir():
        raise UserError("exists and is not a directory", str(out))
    code = spec.code_version()
    tasks = spec.plan(camp, out, code)           # every override validated: before any work
    pool = open_pool(workers, scheduler, connect_timeout_s)  # an unreachable scheduler: before any work
    outcome = Outcome(out, pool.description, len(tasks))
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create the campaign directory ({exc.strerror})", str(out)) from None
        with _Lock(out), Ledger(out) as led:
            if camp.path != "<string>" and Path(camp.path).is_file():
                atomic_write_text(out / "campaign.toml", Path(camp.path).read_text(encoding="utf-8"))
            led.set_meta(name=camp.name, campaign_file=str(camp.path), code_version=code,
                         last_started_at=time.time(), executor=pool.description)
            led.add_planned(tasks, code)
            todo = collections.deque(t for t in tasks if not led.is_finished(t.run_id))
            pending = {t.run_id for t in todo}
            outcome.skipped = [t.name for t in tasks if t.run_id not in pending]
            _loop(pool, led, todo, code, outcome, Progress(f"campaign {camp.name}", len(todo) or None,
                                                         stream=stream, enabled=progress))
            rows = led.rows([t.run_id for t in tasks])
            outcome.summary_csv = write_csv(out / "summary.csv", rows)
            if camp.parquet:
                outcome.summary_parquet = write_parquet(out / "summary.parquet", rows)
            atomic_write_json(out / "plan.json", [{"run_id": t.run_id, "name": t.name, "scenario": t.scenario_name,
                                                   "params": t.params} for t in tasks])
            if camp.report:
                outcome.report, outcome.report_ok = _report(camp, out, rows)
            else:
                outcome.report = "report: not requested ([outputs] report = false)"
    except KeyboardInterrupt:
        pool.close(cancel=True)
        raise
    finally:
        pool.close()
    outcome.wall_s = time.perf_counter() - t_start
    return outcome


def _loop(pool, led: Ledger, todo: collections.deque, code: str, outcome: Outcome, bar: Progress) -> None:
    inflight: dict = {}
    n = len(todo)
    while todo or inflight:
        while todo and len(inflight) < pool.slots:
            task = todo.popleft()
            led.mark_running(task.run_id)
            inflight[pool.submit(task, code)] = task
        for fut in pool.wait(list(inflight)):
            task = inflight.pop(fut)
            res = pool.result(fut)
            if res["status"] == "done" and is_complete(task.run_dir):
                led.mark_done(task.run_id, res)
                outcome.done.append(task.name)
            else:
                err = res.get("error") or (f"the worker finished but {task.run_dir} has no run.json here (is "
                                           "the campaign directory on a filesystem shared with the workers?)")
                led.mark_failed(task.run_id, err, res.get("traceback", ""), res)
                outcome.failed.append((task.name, err))
            k = len(outcome.done) + len(outcome.failed)
            bar.update(k, f"{k}/{n} ({len(outcome.failed)} failed)")
    bar.close(f"{len(outcome.done)} done, {len(outcome.failed)} failed")


def _report(camp: spec.Campaign, out: Path, rows: list[dict]) -> tuple[str, bool]:
    """Build the campaign report (``reports.build.build_campaign_report``) from the finished
    runs; return ``(one line, ok)``.  A failing report does not lose the campaign: the ledger
    and the summary are already written."""
    try:
        from reports.build import build_campaign_report
    except ImportError as exc:
        return f"report: not built, the reports package is not available ({exc})", True
    dirs = [Path(r["run_dir"]) for r in rows if r["status"] == "done"]
    if not dirs:
        return "report: not built (no finished run)", True
    try:
        html, pdf = build_campaign_report(dirs, out, pdf=camp.pdf, title=f"Campaign {camp.name}")
    except UserError as exc:
        return f"report: not built ({exc})", True
    except Exception as exc:  # noqa: BLE001 - reported, and the exit code says so
        return f"report: FAILED ({type(exc).__name__}: {' '.join(str(exc).split())[:300]})", False
    return f"report: {html}" + (f", {pdf}" if pdf else ""), True


def status(camp: spec.Campaign, out_dir: str | os.PathLike | None = None) -> tuple[str, dict]:
    """The ledger's view of ``camp`` (read-only, safe beside a running campaign): one line of
    counts, then the failed and unfinished runs.  Returns ``(text, {status: [run names]})``."""
    import sqlite3

    out = Path(out_dir or camp.out_dir).resolve()
    tasks = spec.plan(camp, out)
    path = out / "ledger.sqlite"
    if not path.is_file():
        raise UserError("no ledger here: the campaign has not been run into this directory", str(out))
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30.0)
    con.row_factory = sqlite3.Row
    rows = {r["run_id"]: r for r in con.execute(
        "SELECT run_id, name, status, attempts, error, run_dir, code_version FROM runs")}
    con.close()
    planned = {t.run_id for t in tasks}
    others = [r for rid, r in rows.items() if rid not in planned]
    groups: dict[str, list] = {"done": [], "failed": [], "running": [], "pending": []}
    for t in tasks:
        r = rows.get(t.run_id)
        st = r["status"] if r else "pending"
        if st == "done" and not is_complete(r["run_dir"]):
            st = "pending"  # its run directory lost run.json: it will run again
        groups[st].append((t.name, r["error"] if r else None, r["attempts"] if r else 0))
    lines = [f"{camp.name}: {len(tasks)} runs: " + ", ".join(f"{len(v)} {k}" for k, v in groups.items())
             + f"  ({path})"]
    if others:
        versions = sorted({r["code_version"] for r in others})
        lines.append(f"  ({len(others)} other runs in the ledger: an earlier plan or code version "
                     f"{', '.join(versions[:3])}; this code is {spec.code_version()})")
    for name, err, attempts in groups["failed"]:
        lines.append(f"  FAILED {name} (attempts {attempts}): {err}")
    for name, _, attempts in groups["running"]:
        lines.append(f"  running or interrupted {name} (attempts {attempts})")
    return "\n".join(lines), {k: [n for n, _, _ in v] for k, v in groups.items()}

"""The run report, rendered in a second process while the pipeline is still computing.

On a machine with more than one core the runner (:func:`pipeline.runner.run_scenario`) starts a
:class:`ReportWorker` with the run.  While JSBSim flies the truth on one core, the worker imports
matplotlib, Jinja2 and WeasyPrint on the other and warms them up; after each stage it renders the
figure groups (:mod:`reports.figure_groups`) whose input stages have all finished; at the end it
lays out the HTML and the PDF and hands them back, and the runner writes them like every other
artifact (atomically, before ``run.json``).  The worker never writes into the run directory.

What comes back is the report :func:`reports.build.build_run_report` makes in one process
(tested byte for byte); only the wall time differs.  If the worker cannot start, dies or raises,
:meth:`ReportWorker.build` returns ``None`` with the reason in :attr:`ReportWorker.failure` and
the runner builds the report itself: the worker can cost time, never a report.
"""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path

POLL_S = 0.5  # how often a waiting runner checks that the worker is still alive


@dataclass(frozen=True, eq=False)
class Rendered:
    """What the worker hands back: ``html``, ``figures`` (:class:`reports.figures.Fig`, in
    order), ``pdf`` bytes (None without a PDF), its ``timings_s`` (busy time per phase) and
    ``counts`` (PDF parts laid out early and reused)."""

    html: str
    figures: tuple
    pdf: bytes | None
    timings_s: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)


class ReportWorker:
    """Client side: start the process, offer it figure groups, ask for the report, close it.

    The worker is ``python -m reports.worker`` (a fresh interpreter: nothing of the caller's
    ``__main__`` is re-run, unlike multiprocessing's spawn), talking over a socket pair."""

    def __init__(self, run_dir, pdf: bool = True):
        here, child = socket.socketpair()
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])  # this very copy of the code
        env["PYTHONPATH"] = os.pathsep.join([root, env["PYTHONPATH"]]) if env.get("PYTHONPATH") else root
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "reports.worker", str(child.fileno()), str(run_dir), "1" if pdf else "0"],
                pass_fds=(child.fileno(),), env=env, stdin=subprocess.DEVNULL, close_fds=True)
        finally:
            child.close()
        self._conn = Connection(os.dup(here.fileno()))
        here.close()
        self._offered: set[str] = set()
        self.failure: str | None = None

    def offer(self, finished, metrics: dict) -> None:
        """Hand over every figure group whose stages are all in ``finished`` (stage names that
        are done or skipped); ``metrics``: the run's metrics so far."""
        from reports.figure_groups import NEEDS

        from pipeline.rundir import json_text

        groups = [g for g, needs in NEEDS.items() if g not in self._offered and needs <= set(finished)]
        # the metrics exactly as metrics.json will hold them (key order, types): what the worker
        # renders early must be what the final report renders
        if self._send(("figures", groups, json_text(metrics), sorted(finished))):
            self._offered.update(groups)

    def build(self, manifest: dict) -> Rendered | None:
        """The finished report for ``manifest`` (metrics.json must be written), or None with
        :attr:`failure` set."""
        if not self._send(("build", manifest)):
            return None
        try:
            while not self._conn.poll(POLL_S):
                if self._proc.poll() is not None:
                    self.failure = f"the report worker died (exit code {self._proc.returncode})"
                    return None
            reply = self._conn.recv()
        except (EOFError, OSError) as exc:
            self.failure = f"the report worker's connection broke ({exc!r})"
            return None
        if reply[0] != "ok":
            self.failure = "the report worker raised:\n" + reply[1]
            return None
        return reply[1]

    def close(self) -> None:
        self._send(("stop",))
        self._conn.close()
        try:
            self._proc.wait(2.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()

    def _send(self, msg) -> bool:
        if self.failure is not None:
            return False
        try:
            self._conn.send(msg)
            return True
        except (OSError, ValueError) as exc:
            self.failure = f"could not reach the report worker ({exc!r})"
            return False


# ----------------------------------------------------------------------------- worker side
def _warm() -> None:
    """Import the report's libraries and run each once (font discovery, WeasyPrint's style
    machinery): work the first real figure and page would otherwise pay on the critical path."""
    from reports import build, plots_errors, plots_flight  # noqa: F401
    from reports.figures import finish, new_figure

    fig = new_figure(1.0, 1.0)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    finish(fig, "warm", "warm-up")
    build.environment().get_template("run.html.j2")
    build.html_to_pdf(f"<html><head><style>{build.css()}</style></head><body><p>1.0 m</p></body></html>")


def _prepare_parts(run, figures: dict, finished: set, prepared: set, cache) -> set:
    """Lay out the print parts whose stages have finished (and whose figures are made) ahead of
    the build; returns the parts prepared now.  The early rendering sees the metrics so far and
    no later figures: the build reuses a part only if its final HTML is the same string."""
    from reports import figure_groups, print_pdf
    from reports.build import render_run

    ready = {p for p, needs in print_pdf.NEEDS.items() if needs <= finished
             and all(g in figures for g in print_pdf.FIGURES[p])}
    if not ready - prepared:
        return set()
    rep = render_run(run, {**{g: [] for g in figure_groups.GROUPS}, **figures})
    return print_pdf.prepare(rep.print_html, ready, cache)


def serve(conn, run_dir: str, pdf: bool) -> None:
    """The worker's loop: ``("figures", groups, metrics_json, finished_stages)`` (render those
    figure groups, lay out the print parts that are ready), ``("build", manifest)`` (answer
    ``("ok", Rendered)`` or ``("error", traceback)``), ``("stop",)``; returns when told to stop
    or when the runner is gone (end of the socket)."""
    from reports import figure_groups, print_pdf
    from reports.build import render_run
    from reports.rundata import load_run

    try:
        _warm()
    except Exception:  # noqa: BLE001 - a real problem shows (and is reported) at build time
        pass
    figures: dict = {}
    parts, prepared = print_pdf.PartCache(), set()
    busy = {"figures": 0.0, "early_pdf": 0.0}
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg[0] == "figures":
            _, groups, metrics, finished = msg
            t0 = time.perf_counter()
            try:
                run = load_run(run_dir, {"kind": "run"}, metrics=json.loads(metrics))
                figures.update(figure_groups.render(run, groups))
                t1 = time.perf_counter()
                busy["figures"] += t1 - t0
                if pdf:
                    prepared |= _prepare_parts(run, figures, set(finished), prepared, parts)
                busy["early_pdf"] += time.perf_counter() - t1
            except Exception:  # noqa: BLE001 - not kept: made again at build time, where it is reported
                pass
        elif msg[0] == "build":
            try:
                t0 = time.perf_counter()
                rep = render_run(load_run(run_dir, msg[1]), figures)
                t1 = time.perf_counter()
                hits = parts.hits
                data = print_pdf.print_pdf(rep.print_html, parts) if pdf else None
                t2 = time.perf_counter()
                out = Rendered(rep.html, rep.figures, data,
                               {**busy, "html": t1 - t0, "pdf": t2 - t1, "late_figures": rep.timings_s["figures"]},
                               {"pdf_parts_reused": parts.hits - hits})
                conn.send(("ok", out))
            except BaseException:  # noqa: BLE001 - reported to the runner, which builds the report itself
                try:
                    conn.send(("error", traceback.format_exc()))
                except (OSError, ValueError):
                    return
        else:
            return


def main(argv=None) -> int:
    """``python -m reports.worker FD RUN_DIR PDF``: serve the runner on the socket ``FD``."""
    from reports import worker  # not __main__: what it sends must unpickle as reports.worker.*

    import signal

    fd, run_dir, pdf = (argv if argv is not None else sys.argv[1:])
    # Ctrl-C reaches the whole process group: the run handles it and closes this worker's socket
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    worker.serve(Connection(int(fd)), run_dir, pdf == "1")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

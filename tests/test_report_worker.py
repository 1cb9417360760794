"""The report worker (reports/worker.py): a second process renders the report while the stages run.
Its report must be the one a single process makes (figures byte for byte, HTML and PDF text
equal), figure groups rendered early from partial metrics must equal those rendered at the end,
and any failure of the worker must leave the runner building the report itself."""
from __future__ import annotations

import json
import re

import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("weasyprint")
pypdf = pytest.importorskip("pypdf")

from reports import figure_groups  # noqa: E402
from reports.build import render_run  # noqa: E402
from reports.rundata import load_run  # noqa: E402
from reports.worker import ReportWorker  # noqa: E402

SCENARIO = "c172p_short"
#: metrics.json sections as the runner has them after each stage (what the worker is offered)
AFTER = {"truth": ("scenario", "aircraft", "flight_hash", "flight"),
         "covariance": ("imu", "covariance"), "budget": ("budget",),
         "montecarlo": ("closure", "montecarlo", "checks", "linear_vs_nonlinear"), "exports": ("exports",)}
# (the runner's stage order: pipeline.runner.STAGES)


def _scenario():
    from pipeline.flight.canned import canned_scenario
    from pipeline.scenario import apply_overrides

    return apply_overrides(canned_scenario(SCENARIO), {"ins.runs": 12, "ins.imu_rate_hz": 50.0})


@pytest.fixture(scope="module")
def worker_run(tmp_path_factory):
    """A whole run whose report the worker built (the runner's default)."""
    from pipeline.runner import run_scenario

    d = tmp_path_factory.mktemp("runs") / "worker"
    run_scenario(_scenario(), d, quiet=True, argv=["inspipe", "run", SCENARIO])
    return d


def _normalized(html: str) -> str:
    return re.sub(r"report built \d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC", "report built <t>", html)


def test_runner_report_comes_from_the_worker(worker_run):
    man = json.loads((worker_run / "run.json").read_text())
    assert man["stages"]["report"] == "done"
    assert {"report_worker_figures_s", "report_worker_pdf_s"} <= set(man["performance"])
    assert {"report.html", "report.pdf", "report_assets"} <= set(man["artifacts"])
    pages = pypdf.PdfReader(worker_run / "report.pdf").pages
    assert len(pages) >= 8 and "INS error report" in pages[0].extract_text()


def test_worker_report_equals_the_single_process_report(worker_run):
    """Same manifest, same run directory: the worker (figure groups offered stage by stage with
    the metrics of that moment, as the runner does) and render_run in this process agree."""
    metrics = json.loads((worker_run / "metrics.json").read_text())
    manifest = json.loads((worker_run / "run.json").read_text())
    w = ReportWorker(worker_run)
    try:
        finished, partial = [], {}
        for stage, keys in AFTER.items():
            finished.append(stage)
            partial.update({k: metrics[k] for k in keys if k in metrics})
            w.offer(finished, dict(partial))
        got = w.build(manifest)
    finally:
        w.close()
    assert got is not None, w.failure
    want = render_run(load_run(worker_run, manifest))
    assert [f.key for f in got.figures] == [f.key for f in want.figures]
    for a, b in zip(got.figures, want.figures):
        assert a.png == b.png, f"figure {a.key} differs"
    assert _normalized(got.html) == _normalized(want.html)
    assert got.timings_s["late_figures"] < got.timings_s["figures"]  # they were made early
    assert got.counts["pdf_parts_reused"] == 3  # flight, notes and results were laid out while stages ran
    from io import BytesIO

    from reports.print_pdf import print_pdf
    text = lambda pdf: [_normalized(p.extract_text()) for p in pypdf.PdfReader(BytesIO(pdf)).pages]  # noqa: E731
    assert text(got.pdf) == text(print_pdf(want.print_html))


def test_pdf_parts_number_on_and_a_changed_part_is_laid_out_again(worker_run):
    """The parts' pages are numbered 1..N in order; the cache serves a part only for the same
    HTML and first page."""
    from io import BytesIO

    from reports import print_pdf as P

    rep = render_run(load_run(worker_run))
    cache = P.PartCache()
    pdf = P.print_pdf(rep.print_html, cache)
    pages = pypdf.PdfReader(BytesIO(pdf)).pages
    assert [p.extract_text().rstrip().rsplit("\n", 1)[-1] for p in pages] == [f"page {i + 1}" for i in range(len(pages))]
    names = [n for n, _ in P.split(rep.print_html)[1]]
    assert names == ["front", "flight", "notes", "results", "provenance"] and cache.hits == 0
    P.print_pdf(rep.print_html, cache)
    assert cache.hits == 5
    changed = rep.print_html.replace("Maneuver table (flown)", "Maneuver table (as flown)")
    P.print_pdf(changed, cache)
    assert cache.hits == 9  # all but the changed flight part reused (its page count is unchanged)


def test_early_figure_groups_equal_late_ones(worker_run):
    """Each group rendered from the metrics the runner had when it offered it is the group
    rendered from the final metrics.json."""
    metrics = json.loads((worker_run / "metrics.json").read_text())
    late = figure_groups.render(load_run(worker_run))
    partial, seen = {}, set()
    for stage, keys in AFTER.items():
        seen.add(stage)
        partial.update({k: metrics[k] for k in keys if k in metrics})
        run = load_run(worker_run, {"kind": "run"}, metrics=dict(partial))
        for g, needs in figure_groups.NEEDS.items():
            if needs <= seen and needs & {stage}:
                assert [f.png for f in figure_groups.render(run, [g])[g]] == [f.png for f in late[g]], g


def test_a_dead_worker_is_reported_not_fatal(worker_run):
    w = ReportWorker(worker_run)
    try:
        w._proc.kill()
        w._proc.wait()
        assert w.build(json.loads((worker_run / "run.json").read_text())) is None
        assert w.failure and ("died" in w.failure or "connection" in w.failure or "reach" in w.failure)
    finally:
        w.close()


def test_runner_builds_the_report_itself_when_the_worker_fails(tmp_path, monkeypatch):
    from pipeline.runner import run_scenario

    def fail(self, manifest):
        self.failure = "the report worker raised:\nRuntimeError: injected"
        return None

    monkeypatch.setattr(ReportWorker, "build", fail)
    d = tmp_path / "fallback"
    run_scenario(_scenario(), d, quiet=True, only=("truth", "report"))
    man = json.loads((d / "run.json").read_text())
    assert man["stages"]["report"].startswith("done (in this process: the report worker raised")
    assert (d / "report.pdf").stat().st_size > 0 and (d / "report.html").stat().st_size > 0

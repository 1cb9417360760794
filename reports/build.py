"""Build the HTML and PDF reports of a run directory (and of a campaign: :mod:`reports.campaign`).

    html_path, pdf_path = build_run_report("runs/c172p_pattern")

The HTML is self-contained (CSS inline, plots embedded as base64 PNG, no external references);
the PDF is the same HTML through WeasyPrint.  Both are written atomically next to the run's
other artifacts (``report.html``, ``report.pdf``; the figures also as PNG in ``report_assets/``).
"""
from __future__ import annotations

import datetime as _dt
import time
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.rundir import atomic_write_bytes, atomic_write_text
from pipeline.usererror import UserError

TEMPLATES = Path(__file__).resolve().parent / "templates"
HTML_NAME, PDF_NAME, ASSETS = "report.html", "report.pdf", "report_assets"


@dataclass(frozen=True, eq=False)
class Report:
    """A rendered report: ``html`` text, ``figures`` (in order), ``numbers`` (every
    :class:`~reports.numbers.Num` shown, in order), ``sections`` (id -> present), ``timings_s``."""

    html: str
    print_html: str
    figures: tuple
    numbers: tuple
    sections: dict
    timings_s: dict = field(default_factory=dict)


def _require(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise UserError(f"the report needs the Python package {module!r}: pip install 'ins-error-pipeline[report]'",
                        "inspipe report") from None


def report_versions() -> dict:
    out = {}
    for mod in ("matplotlib", "jinja2", "weasyprint"):
        try:
            out[mod] = __import__(mod).__version__
        except (ImportError, AttributeError):
            pass
    return out


def environment():
    jinja2 = _require("jinja2")
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             autoescape=jinja2.select_autoescape(["html", "j2"]),
                             trim_blocks=True, lstrip_blocks=True, undefined=jinja2.StrictUndefined)
    return env


def css() -> str:
    return (TEMPLATES / "report.css").read_text(encoding="utf-8")


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S")


def render_run(run, figures: dict | None = None) -> Report:
    """Render the HTML of a loaded :class:`~reports.rundata.RunData`.  ``figures``: groups of
    :mod:`reports.figure_groups` rendered already (by the report worker); the others are
    rendered here."""
    _require("matplotlib")
    from pipeline import __version__
    from reports import figure_groups
    from reports import sections as S
    from reports.numbers import Ledger

    led = Ledger()
    tm = {}
    t0 = time.perf_counter()
    figures = dict(figures or {})
    todo = [g for g in figure_groups.GROUPS if g not in figures]
    figures.update(figure_groups.render(run, todo))
    tm["figures"] = time.perf_counter() - t0
    head = S.headline(run, led)
    scen = S.scenario_section(run, led)
    fl = S.flight_section(run, led, figures["flight"])
    er = S.errors_section(run, led, figures["errors"])
    bu = S.budget_section(run, led, figures["budget"])
    ch = S.checks_section(run, led, figures["checks"])
    notes = S.model_notes(run)
    prov = S.provenance(run, led, report_versions())
    figures = [*fl["figures"], *er["figures"], *bu["figures"], *ch["figures"]]
    fignum = {f.key: i + 1 for i, f in enumerate(figures)}
    sections = {"scenario": bool(scen["initial"] or scen["commanded"]), "flight": fl["present"],
                "errors": er["present"], "budget": bu["present"], "checks": ch["present"],
                "notes": True, "provenance": True}
    # the model (states, frames, errata) before the results it explains
    toc = [("scenario", "Scenario", sections["scenario"]), ("flight", "Flight", fl["present"]),
           ("notes", "Model notes", True), ("errors", "Navigation errors", er["present"]),
           ("budget", "Error budget", bu["present"]), ("checks", "Model checks", ch["present"]),
           ("provenance", "Provenance", True)]
    imu_grade = next((r["value"] for r in scen["imu"] if r["key"] == "grade"), None)
    t2 = time.perf_counter()
    template = environment().get_template("run.html.j2")
    ctx = dict(version=__version__, css=css(), s=scen, f=fl, e=er, b=bu, c=ch, n=notes, prov=prov,
               headline=head, absent=run.absent, toc=toc, fignum=fignum, imu_grade=imu_grade,
               built_utc=_utc_now(), metrics_sha256=run.metrics_sha256 or "n/a")
    html = template.render(**ctx, print_mode=False)
    print_html = template.render(**ctx, print_mode=True)
    tm["html"] = time.perf_counter() - t2
    return Report(html=html, print_html=print_html, figures=tuple(figures), numbers=tuple(led.items),
                  sections=sections, timings_s=tm)


def weasy_html(html: str):
    """A WeasyPrint document source for a self-contained HTML string (no network: only data:
    URIs are served)."""
    weasyprint = _require("weasyprint")
    from weasyprint import urls

    if hasattr(urls, "URLFetcher"):  # WeasyPrint >= 68
        fetcher = urls.URLFetcher(allowed_protocols={"data"}, fail_on_errors=True)
    else:  # older: a function; only data: URIs are served
        def fetcher(url, *a, **k):
            if not url.startswith("data:"):
                raise ValueError(f"report must be self-contained; refused to fetch {url}")
            return urls.default_url_fetcher(url, *a, **k)
    return weasyprint.HTML(string=html, url_fetcher=fetcher)


def html_to_pdf(html: str) -> bytes:
    """The PDF of a self-contained HTML string, as one document (WeasyPrint)."""
    return weasy_html(html).write_pdf()


def write_outputs(html: str, figures, out_dir: Path, pdf: bool = True, stem: str = "report",
                  print_html: str | None = None, pdf_bytes: bytes | None = None) -> tuple[Path, Path | None]:
    """Write ``<stem>.html``, the figures' PNGs and (``pdf``) ``<stem>.pdf``: ``pdf_bytes`` when
    given (made elsewhere, e.g. by the report worker), else made here from ``print_html`` (the
    print rendering of a run report, laid out in parts) or from ``html``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    assets = out_dir / f"{stem}_assets"
    assets.mkdir(exist_ok=True)
    keep = {f"{f.key}.png" for f in figures}
    for old in assets.glob("*.png"):  # figures of an earlier build that this one does not have
        if old.name not in keep:
            old.unlink()
    for f in figures:
        atomic_write_bytes(assets / f"{f.key}.png", f.png)
    html_path = atomic_write_text(out_dir / f"{stem}.html", html)
    if pdf and pdf_bytes is None:
        if print_html is not None:  # a run report: laid out in parts (reports.print_pdf)
            from reports.print_pdf import print_pdf

            pdf_bytes = print_pdf(print_html)
        else:
            pdf_bytes = html_to_pdf(html)
    pdf_path = atomic_write_bytes(out_dir / f"{stem}.pdf", pdf_bytes) if pdf else None
    return html_path, pdf_path


def build_run_report(run_dir, manifest: dict | None = None, out_dir=None, pdf: bool = True,
                     return_report: bool = False, figures: dict | None = None):
    """Build ``report.html`` and ``report.pdf`` of the run directory ``run_dir``.

    ``manifest``: pass the manifest when building before ``run.json`` is written (the runner);
    otherwise ``run_dir`` must be a complete run (else :class:`pipeline.UserError`).
    ``out_dir``: where to write (default: the run directory).  Returns ``(html_path, pdf_path)``
    (``pdf_path`` None with ``pdf=False``), plus the :class:`Report` if ``return_report``.
    ``figures``: figure groups rendered already (see :func:`render_run`).
    """
    from reports.rundata import load_run

    t0 = time.perf_counter()
    run = load_run(run_dir, manifest)
    t_load = time.perf_counter() - t0
    rep = render_run(run, figures)
    t1 = time.perf_counter()
    html_path, pdf_path = write_outputs(rep.html, rep.figures, Path(out_dir) if out_dir else run.path, pdf,
                                        print_html=rep.print_html)
    rep.timings_s.update(load=t_load, write_pdf=time.perf_counter() - t1,
                         total=time.perf_counter() - t0)
    return (html_path, pdf_path, rep) if return_report else (html_path, pdf_path)


def build_campaign_report(runs, out_dir, pdf: bool = True, title: str | None = None):
    """Campaign report of many runs (a campaign directory or a list of run directories) into
    ``out_dir`` (``campaign_report.html`` / ``.pdf``); see :mod:`reports.campaign`."""
    from reports.campaign import build

    return build(runs, Path(out_dir), pdf=pdf, title=title)

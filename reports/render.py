"""What the run and campaign reports share: templates, CSS, versions, and writing the HTML,
its figures and the PDF (WeasyPrint) atomically."""
from __future__ import annotations

import datetime as _dt
from pathlib import Path

from pipeline.rundir import atomic_write_bytes, atomic_write_text
from pipeline.usererror import UserError

TEMPLATES = Path(__file__).resolve().parent / "templates"
HTML_NAME, PDF_NAME, ASSETS = "report.html", "report.pdf", "report_assets"


def require(module: str):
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
        except Exception:  # noqa: BLE001 - absent, or present without its system libraries (OSError)
            pass
    return out


def environment():
    jinja2 = require("jinja2")
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             autoescape=jinja2.select_autoescape(["html", "j2"]),
                             trim_blocks=True, lstrip_blocks=True, undefined=jinja2.StrictUndefined)
    return env


def css() -> str:
    return (TEMPLATES / "report.css").read_text(encoding="utf-8")


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S")


def weasy_html(html: str):
    """A WeasyPrint document source for a self-contained HTML string (no network: only data:
    URIs are served)."""
    weasyprint = require("weasyprint")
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
                  print_html: str | None = None) -> tuple[Path, Path | None]:
    """Write ``<stem>.html``, the figures' PNGs and (``pdf``) ``<stem>.pdf``, laid out from
    ``print_html`` (the print rendering of a run report) or from ``html``."""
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
    pdf_path = None
    if pdf:
        pdf_path = atomic_write_bytes(out_dir / f"{stem}.pdf", html_to_pdf(print_html or html))
    else:  # a report.pdf of an earlier build would no longer match the HTML
        (out_dir / f"{stem}.pdf").unlink(missing_ok=True)
    return html_path, pdf_path

"""The run report's PDF, laid out in parts that can be laid out at different times.

WeasyPrint lays a document out in one pass whose cost grows with its boxes; the run report's
scenario and flight sections (long per-segment tables, four figures) are a third of it and depend
only on the truth flight and the scenario.  The print rendering of the report
(:func:`reports.build.render_run`, ``print_html``) therefore marks its parts
(``<!--print-part:NAME-->``): ``front`` (title and summary), ``flight`` (scenario and flight
sections), ``notes`` (the model), ``results`` (errors, budget, checks) and ``provenance``.  Each part is laid out as a document of its own, its page numbers
starting where the previous part ends, and the pages are joined into one PDF (internal links,
bookmarks and running headers carry over).

:class:`PartCache` keeps laid-out parts keyed by their exact HTML and first page number: the
report worker lays the flight part out while the Monte Carlo still runs, and the final build
reuses it only if the final HTML of that part is the same string (else lays it out again), so the
PDF never depends on when a part was made.  Footers say "page N" (a part laid out early cannot
know the total, which every PDF viewer shows anyway).
"""
from __future__ import annotations

import re

PARTS = ("front", "flight", "notes", "results", "provenance")
MARK = "<!--print-part:{}-->"
#: parts that can be laid out ahead of the build: the pipeline stages whose outputs they show
#: and the figure groups (reports.figure_groups) they hold.  The front (the summary quotes
#: metrics.json's hash) and the provenance (the run's manifest) are laid out at the build.
NEEDS = {"flight": frozenset({"truth", "covariance"}), "notes": frozenset({"truth", "covariance"}),
         "results": frozenset({"truth", "covariance", "budget", "montecarlo"})}
FIGURES = {"flight": ("flight",), "notes": (), "results": ("errors", "budget", "checks")}
FRONT_PAGES = 1  # the title page, as ahead-of-time layout assumes (else those parts are laid out again)
_TITLE = re.compile(r"<title>(.*?)</title>", re.S)


def split(print_html: str) -> tuple[str, list[tuple[str, str]]]:
    """``(head, [(part, body_html), ...])`` of a print rendering: ``head`` is everything up to
    and including ``<body>``; parts in document order (a part the HTML does not mark is empty)."""
    i = print_html.index("<body>") + len("<body>")
    j = print_html.rindex("</body>")
    head, body = print_html[:i], print_html[i:j]
    cuts = [(body.find(MARK.format(p)), p) for p in PARTS[1:]]
    bounds = [0] + [c for c, _ in cuts if c >= 0] + [len(body)]
    names = ["front"] + [p for c, p in cuts if c >= 0]
    return head, [(n, body[a:b]) for n, a, b in zip(names, bounds[:-1], bounds[1:])]


def _css_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ") + '"'


def part_html(head: str, body: str, first_page: int) -> str:
    """A standalone document of one part: its pages numbered from ``first_page``; the running
    title a literal (the part may not contain the title that sets it)."""
    m = _TITLE.search(head)
    title = _css_string(m.group(1).strip()) if m else '""'
    page_css = (f"<style>@page {{ @top-left {{ content: {title}; }} "
                f"@bottom-center {{ content: \"page \" counter(page); }} }} "
                f"@page :first {{ counter-reset: page {first_page}; }}</style>")
    return head.replace("</head>", page_css + "</head>", 1) + body + "</body></html>"


class PartCache:
    """Laid-out parts (WeasyPrint documents) by ``(part HTML, first page)``."""

    def __init__(self):
        self._docs: dict = {}
        self.hits = 0

    def get(self, html: str):
        doc = self._docs.get(html)
        if doc is not None:
            self.hits += 1
        return doc

    def put(self, html: str, doc) -> None:
        self._docs[html] = doc


def layout(html: str, cache: PartCache | None = None):
    """The WeasyPrint document of one part's HTML (from ``cache`` when it has it)."""
    doc = cache.get(html) if cache is not None else None
    if doc is None:
        from reports.build import weasy_html

        doc = weasy_html(html).render()
        if cache is not None:
            cache.put(html, doc)
    return doc


def prepare(print_html: str, ready, cache: PartCache) -> set:
    """Lay out ahead of time, into ``cache``, the leading run of parts after the front that are
    all in ``ready`` (page numbers follow on from a :data:`FRONT_PAGES` front); returns the
    parts laid out (or found laid out)."""
    head, parts = split(print_html)
    done, page = set(), 1 + FRONT_PAGES
    for name, body in parts[1:]:
        if name not in ready:
            break
        page += len(layout(part_html(head, body, page), cache).pages)
        done.add(name)
    return done


def print_pdf(print_html: str, cache: PartCache | None = None) -> bytes:
    """The PDF of a print rendering: its parts laid out in order (each numbered on from the
    last), joined."""
    head, parts = split(print_html)
    docs, page = [], 1
    for _, body in parts:
        doc = layout(part_html(head, body, page), cache)
        docs.append(doc)
        page += len(doc.pages)
    pages = [p for d in docs for p in d.pages]
    return docs[0].copy(pages).write_pdf()

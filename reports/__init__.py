"""Scripted HTML and PDF reports of run directories and campaigns.

* :func:`reports.build.build_run_report` — one run directory (``docs/run_directory.md``) →
  ``report.html`` (self-contained: plots embedded as base64 PNG, no external references) and
  ``report.pdf`` (the same template through WeasyPrint).
* :func:`reports.build.build_campaign_report` — many runs → a matrix of final horizontal σ by
  maneuver × IMU grade, ranked tables and links to each run's report.

Every number shown that comes from ``metrics.json`` is formatted by :func:`reports.fmt.fmt`
(the one formatting function) and carries its key (``title`` attribute) so it can be traced.
Dependencies: matplotlib, jinja2, typst (the PDF compiler ships in typst's wheel).
"""

"""``inspipe report RUN_DIR [RUN_DIR ...]``: HTML and PDF report of a run (or of a campaign)."""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("report", help="build report.html (self-contained) and report.pdf of a run directory")
    p.add_argument("run_dir", nargs="+", help="run directory (or, with --campaign, several / a campaign directory)")
    p.add_argument("-o", "--output", default=None,
                   help="output directory (default: the run directory; required with --campaign)")
    p.add_argument("--campaign", action="store_true",
                   help="one campaign report over the given run directories (or those under a directory)")
    p.add_argument("--no-pdf", action="store_true", help="HTML only")
    p.set_defaults(func=run)


def run(args) -> int:
    from pipeline.usererror import UserError
    from reports.build import build_campaign_report, build_run_report

    if args.campaign:
        if not args.output:
            raise UserError("--campaign needs -o/--output (where to write the campaign report)", "inspipe report")
        runs = args.run_dir[0] if len(args.run_dir) == 1 else args.run_dir
        html, pdf = build_campaign_report(runs, Path(args.output), pdf=not args.no_pdf)
        print(f"campaign report: {html}" + (f", {pdf}" if pdf else ""))
        return 0
    if len(args.run_dir) > 1 and args.output:
        raise UserError("-o/--output with several run directories: use --campaign, or one run at a time",
                        "inspipe report")
    for d in args.run_dir:
        html, pdf, rep = build_run_report(Path(d), out_dir=args.output, pdf=not args.no_pdf, return_report=True)
        if "pdf" in rep.notes:
            import sys

            sys.stderr.write(f"inspipe report: warning: no PDF: {rep.notes['pdf']}\n")
        print(f"report: {html}" + (f", {pdf}" if pdf else ""))
    return 0

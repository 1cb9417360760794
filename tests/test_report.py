"""Reports: built from real run directories (truth from the runner, covariance / budget / Monte
Carlo arrays and metrics from the committed analysis code), checked for traceable numbers,
self-containment, figure/page counts, axis units and bad input."""
from __future__ import annotations

import html.parser
import json
import re
import shutil

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("typst")
pypdf = pytest.importorskip("pypdf")

from pipeline.usererror import UserError  # noqa: E402
from reports import figures as F  # noqa: E402
from reports.build import build_campaign_report, build_run_report  # noqa: E402
from reports.fmt import fmt, get, parse_key  # noqa: E402

SCENARIO = "c172p_short"
FLIGHT_FIGURES = 4  # 3-D, ground track, kinematics history, accelerations/attitude
ERROR_FIGURES = 4   # states, horizontal/vertical, budget, Monte Carlo consistency
MAJOR_SECTIONS = 7  # each starts a page, after the summary page


@pytest.fixture(scope="module")
def truth_run(tmp_path_factory):
    """A run directory with the truth stage only (the other stages "skipped: not requested")."""
    from pipeline.flight.canned import canned_scenario
    from pipeline.runner import run_scenario

    d = tmp_path_factory.mktemp("runs") / "truth_only"
    run_scenario(canned_scenario(SCENARIO), d, quiet=True, argv=["inspipe", "run", SCENARIO], only=("truth",),
                 report=False)
    return d


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """Every stage of the runner (truth, covariance, budget, Monte Carlo of both replicas with
    closure, consistency and linear-vs-nonlinear checks, exports): tactical grade, 8-state
    strapdown model, 20 Monte Carlo runs; the report is built by the tests."""
    from pipeline.flight.canned import canned_scenario
    from pipeline.runner import run_scenario
    from pipeline.scenario import apply_overrides

    d = tmp_path_factory.mktemp("runs") / "full"
    scn = apply_overrides(canned_scenario(SCENARIO), {"imu.grade": "tactical", "analysis.states": 8,
                                                      "analysis.mechanization": "strapdown",
                                                      "ins.mechanization": "both", "ins.runs": 20,
                                                      "ins.imu_rate_hz": 50.0})
    run_scenario(scn, d, quiet=True, argv=["inspipe", "run", SCENARIO, "--set", "imu.grade=tactical"], report=False)
    return d


@pytest.fixture(scope="module")
def full_report(full_run):
    html_path, pdf_path, rep = build_run_report(full_run, return_report=True)
    text = " ".join(p.extract_text() for p in pypdf.PdfReader(pdf_path).pages)
    return html_path, pdf_path, rep, text


@pytest.fixture(scope="module")
def truth_report(truth_run):
    html_path, pdf_path, rep = build_run_report(truth_run, return_report=True)
    text = " ".join(p.extract_text() for p in pypdf.PdfReader(pdf_path).pages)
    return html_path, pdf_path, rep, text


def _squash(s: str) -> str:
    return re.sub(r"\s+", "", s)


# ----------------------------------------------------------------------------- traceability
def test_pdf_text_has_key_figures_of_metrics_exactly_as_rounded(full_run, full_report):
    _, _, rep, text = full_report
    m = json.loads((full_run / "metrics.json").read_text())
    keys = ["flight.duration_s", "flight.max_load_factor_g", "flight.max_bank_deg", "flight.max_v_down_mps",
            "covariance.sigma_h_m.final", "covariance.sigma_h_m.peak", "covariance.cep_m.final",
            "covariance.drift_rate_nmi_h", "checks.0"]
    keys += [f'budget.metrics.sigma_h_m.contributions["{s}"].final' for s in m["budget"]["sources"]]
    keys += [f"imu.sources[{i}].sigma[0]" for i in range(len(m["imu"]["sources"]))]
    keys += [f"closure.{mech}.horizontal_m_per_h" for mech in m["closure"]]
    keys += [f"montecarlo.strapdown.consistency.sigma_ratio.{st}.max" for st in ("dv_N", "dL", "psi_D")]
    flat = _squash(text)
    for k in keys:
        if k == "checks.0":
            v = m["checks"][0]["value"]
        else:
            v = get(m, k)
        assert v is not None, k
        assert _squash(fmt(v)) in flat, f"{k} = {v!r} formatted {fmt(v)!r} not in the PDF text"


def test_every_metrics_number_shown_is_the_formatted_metrics_value(full_run, full_report):
    _, _, rep, text = full_report
    m = json.loads((full_run / "metrics.json").read_text())
    flat = _squash(text)
    traced = 0
    for n in rep.numbers:
        if not n.source.startswith("metrics.json: "):
            continue
        key = n.source[len("metrics.json: "):]
        if "[*]" in key:  # counts over a list (checks passed)
            continue
        key = key.replace(" (all axes)", "")

        def lookup(k):
            node = m
            for part in parse_key(k):
                node = node[part]
            return node

        if ", " in key:  # an aggregate: every listed flag must hold (the Monte Carlo headline)
            flags = [lookup(k) for k in key.split(", ")]
            assert all(isinstance(f, bool) for f in flags), key
            assert fmt(all(flags)) == n.text, key
            continue
        node = lookup(key)
        assert fmt(node) == n.text, key
        assert _squash(n.text) in flat, f"{key}: {n.text} not in the PDF"
        traced += 1
    assert traced >= 40  # flight, segments, covariance, budget, checks, Monte Carlo figures
    # the key-by-key listings of the HTML only: there, each exactly as metrics.json rounds it
    html_text = _squash(full_report[0].read_text(encoding="utf-8"))
    assert len(rep.appendix_numbers) > 50
    for n in rep.appendix_numbers:
        assert fmt(n.value) == n.text and _squash(n.text) in html_text, n.source


def test_fmt_rounds_to_four_significant_digits_without_surprises():
    rng = np.random.default_rng(20261213)
    x = rng.uniform(1, 10, 2000) * 10.0 ** rng.integers(-12, 14, 2000) * rng.choice([-1, 1], 2000)
    for v in x:
        s = fmt(float(v))
        # half a unit of the 4th significant digit, relative to the value
        assert abs(float(s) - v) <= 5e-4 * abs(v) * (1 + 1e-12), (v, s)
        assert ("e" in s) != (1e-4 <= abs(float(s)) < 1e12), (v, s)
    assert [fmt(v) for v in (True, False, None, float("nan"), 7, -0.0, 9999.96)] == \
        ["pass", "FAIL", "n/a", "n/a", "7", "0", "10000"]


# ----------------------------------------------------------------------------- self-contained
class _Refs(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.tags = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for k, v in attrs:
            if k in ("src", "href", "srcset", "poster", "data", "action") and v is not None:
                self.refs.append((tag, k, v))


def _external(html_text: str, allow_relative_links: bool = False) -> list:
    p = _Refs()
    p.feed(html_text)
    bad = [r for r in p.refs if not (r[2].startswith("data:") or r[2].startswith("#")
                                     or (allow_relative_links and r[0] == "a" and "://" not in r[2]))]
    bad += [t for t in p.tags if t in ("link", "script", "iframe", "object", "embed")]
    css_urls = re.findall(r"url\(\s*['\"]?(?!data:)[^)]*\)|@import", html_text)
    return bad + css_urls


def test_html_has_no_external_references(full_report, truth_report):
    for html_path, *_ in (full_report, truth_report):
        text = html_path.read_text(encoding="utf-8")
        assert _external(text) == []
        assert "http://" not in text and "https://" not in text
    # the checker itself catches the usual offenders
    assert len(_external('<img src="a.png"><link rel="stylesheet" href="s.css"><style>@import "x";</style>')) == 4


# ----------------------------------------------------------------------------- counts and labels
def test_figure_and_page_counts(full_report, truth_report):
    for (html_path, pdf_path, rep, _), n_fig in ((full_report, FLIGHT_FIGURES + ERROR_FIGURES),
                                                 (truth_report, FLIGHT_FIGURES)):
        text = html_path.read_text(encoding="utf-8")
        assert len(rep.figures) == n_fig
        assert text.count("<img ") == n_fig == text.count("<figcaption>")
        assert len({f.key for f in rep.figures}) == n_fig
        reader = pypdf.PdfReader(pdf_path)
        pages = len(reader.pages)
        # the summary page, then the sections sharing pages: at most 12 pages for a canned flight
        assert 2 <= pages <= 12, pages
        # every page says where it is in the whole ("page N of M": one document, not parts)
        for i, page in enumerate(reader.pages):
            assert f"page {i + 1} of {pages}" in page.extract_text(), i
        # the summary and the major sections are the PDF's bookmarks, in order
        titles = [o.title for o in reader.outline if not isinstance(o, list)]
        assert [t for t in titles if t[0].isdigit()] == [
            "1 Scenario", "2 Flight", "3 Model notes", "4 Navigation errors", "5 Error budget",
            "6 Model checks", "7 Provenance"][:MAJOR_SECTIONS], titles
        assert all(rep.sections[k] for k in ("scenario", "flight", "notes", "provenance"))


def test_every_axis_is_labelled_with_a_unit(full_report):
    rep = full_report[2]
    for f in rep.figures:
        assert f.labels, f.key
        for lab in f.labels:
            for text in lab:
                if text:
                    assert re.search(r"\([^()]+\)\s*$", text) or text in ("error source",), (f.key, text)
        assert len(f.png) > 10_000, f"{f.key}: suspiciously small PNG (empty plot?)"
    fig = F.new_figure(2.0)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("time")  # no unit
    ax.set_ylabel("altitude (m)")
    with pytest.raises(ValueError, match="names no unit"):
        F.finish(fig, "bad", "")


# ----------------------------------------------------------------------------- flight content
def test_maneuver_table_follows_the_physics(truth_run, truth_report):
    """The segment figures the report shows (metrics.json["flight"], from the truth stage: its
    duration, heading and altitude change) against the truth arrays and the commanded maneuvers."""
    from pipeline.flight import trajectory
    from pipeline.flight.canned import canned_scenario
    from reports.flight import load_factor_g

    traj = trajectory.load(truth_run / "truth.npz")
    segs = json.loads((truth_run / "metrics.json").read_text())["flight"]["segments"]
    extras = segs
    assert [e["name"] for e in extras] == [s["name"] for s in segs] == [s[0] for s in traj.segment_spans()]
    # the segments tile the flight
    assert sum(e["duration_s"] for e in extras) == pytest.approx(traj.duration_s, abs=1e-9)
    assert sum(e["alt_change_m"] for e in extras) == pytest.approx(traj.alt_m[-1] - traj.alt_m[0], abs=1e-6)
    n = load_factor_g(traj)
    bank = np.abs(traj.euler_rad[:, 0])
    for seg in canned_scenario(SCENARIO).segments:
        idx = np.flatnonzero(traj.segment == seg.index)
        mid = idx[len(idx) // 3: 2 * len(idx) // 3]
        if seg.type == "level":
            assert abs(np.median(n[mid]) - 1.0) < 0.02
        if seg.type == "turn" and seg.params.get("fpa_deg", 0.0) == 0.0:
            # steady level turn: n = 1/cos(bank); heading change as commanded
            assert np.median(n[mid]) == pytest.approx(1 / np.cos(np.median(bank[mid])), rel=0.03)
            assert abs(extras[seg.index]["heading_change_deg"]) == pytest.approx(abs(seg["heading_change_deg"]), rel=0.1)
    # what the report shows is these numbers, formatted
    flat = _squash(truth_report[3])
    for e in extras:
        assert _squash(fmt(e["heading_change_deg"])) in flat and _squash(fmt(e["alt_change_m"])) in flat


# ----------------------------------------------------------------------------- missing pieces / bad input
def test_missing_pieces_are_named_and_the_report_still_builds(truth_report):
    html_path, pdf_path, rep, text = truth_report
    flat = _squash(text)
    for piece in ("covariance.npz", "montecarlo.npz", "metrics.json:budget", "metrics.json:checks"):
        assert _squash(piece) in flat, piece
    assert not rep.sections["errors"] and not rep.sections["budget"] and not rep.sections["checks"]
    assert "What this run does not contain" in html_path.read_text(encoding="utf-8")


def test_unreadable_array_file_is_reported_not_fatal(truth_run, tmp_path):
    d = tmp_path / "bad_cov"
    shutil.copytree(truth_run, d)
    (d / "covariance.npz").write_bytes(b"not an npz")
    html_path, pdf_path, rep = build_run_report(d, pdf=False, return_report=True)
    assert pdf_path is None
    assert "covariance.npz" in html_path.read_text(encoding="utf-8")
    assert "unreadable" in html_path.read_text(encoding="utf-8")
    assert len(rep.figures) == FLIGHT_FIGURES


def test_a_run_without_flight_metrics_says_so(truth_run, tmp_path):
    """The report reads the run directory only: without metrics.json["flight"] it computes
    nothing of its own, names what is missing, and still builds."""
    d = tmp_path / "no_flight_metrics"
    shutil.copytree(truth_run, d)
    m = json.loads((d / "metrics.json").read_text())
    m.pop("flight")
    (d / "metrics.json").write_text(json.dumps(m))
    html_path, _, rep = build_run_report(d, pdf=False, return_report=True)
    assert not any(n.source.startswith("truth.npz") for n in rep.numbers)
    assert not any(n.source.startswith("metrics.json: flight") for n in rep.numbers)
    assert len(rep.figures) == FLIGHT_FIGURES  # the plots come from truth.npz, which is there


def test_not_a_run_directory_is_a_user_error(tmp_path, cli):
    (tmp_path / "metrics.json").write_text("{}")
    with pytest.raises(UserError, match="run.json"):
        build_run_report(tmp_path)
    r = cli("report", str(tmp_path))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = cli("report", str(tmp_path / "nowhere"))
    assert r.returncode == 2 and "not a directory" in r.stderr


def test_runner_can_build_before_run_json_exists(truth_run, tmp_path):
    """The runner builds the report before writing run.json (the completeness marker): it passes
    the manifest it is about to write."""
    d = tmp_path / "unfinished"
    shutil.copytree(truth_run, d)
    manifest = json.loads((d / "run.json").read_text())
    (d / "run.json").unlink()
    html_path, pdf_path = build_run_report(d, manifest=manifest, pdf=False)
    assert html_path.parent == d and not (d / "run.json").exists()
    assert manifest["scenario_hash"] in html_path.read_text(encoding="utf-8")


def test_cli_report_writes_html(truth_run, tmp_path, cli):
    r = cli("report", str(truth_run), "-o", str(tmp_path), "--no-pdf")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "report.html").stat().st_size > 100_000
    assert not (tmp_path / "report.pdf").exists()


# ----------------------------------------------------------------------------- campaign
def test_campaign_report_matrix_ranking_and_links(full_run, truth_run, full_report, truth_report, tmp_path):
    out = tmp_path / "campaign"
    html_path, pdf_path = build_campaign_report([full_run, truth_run], out)
    text = html_path.read_text(encoding="utf-8")
    m = json.loads((full_run / "metrics.json").read_text())
    assert fmt(m["covariance"]["sigma_h_m"]["final"]) in text
    pdf_text = _squash(" ".join(p.extract_text() for p in pypdf.PdfReader(pdf_path).pages))
    assert _squash(fmt(m["covariance"]["drift_rate_nmi_h"])) in pdf_text
    links = re.findall(r'<a href="([^"]+)"', text)
    targets = {(out / ln).resolve() for ln in links}
    assert (full_run / "report.html").resolve() in targets
    assert all(t.is_file() and t.name == "report.html" for t in targets)
    assert "Runs without a covariance analysis" in text  # the truth-only run
    assert _external(text, allow_relative_links=True) == []
    # a campaign directory is searched for runs; a directory without any is a user error
    html2, _ = build_campaign_report(full_run.parent, tmp_path / "c2", pdf=False)
    assert "tactical" in html2.read_text(encoding="utf-8")
    with pytest.raises(UserError, match="no run directories"):
        build_campaign_report(tmp_path / "c2", tmp_path / "c3", pdf=False)

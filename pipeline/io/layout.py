"""The Foxglove layout shipped beside a run's MCAP (``foxglove_layout.json``).

Import it in Foxglove (Layouts → Import from file) after opening the MCAP: a Map of truth and
INS fixes (with the covariance ellipses), a 3D view following the truth body frame, plots of the
error states, their σ and the IMU, the segment log and the raw truth state.  The plot paths are
generated from the bundle, so every error / σ series of the run has its line.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from pipeline.atomic import write_bytes_atomic
from pipeline.io.bundle import ExportBundle
from pipeline.io.mcap_export import _ins_name_ok

_COLORS = ["#2ca02c", "#d62728", "#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf"]


def _plot(title: str, paths: list[tuple[str, str]]) -> dict:
    return {"title": title, "paths": [
        {"value": v, "label": label, "enabled": True, "timestampMethod": "receiveTime",
         "color": _COLORS[i % len(_COLORS)]} for i, (v, label) in enumerate(paths)],
        "showLegend": True, "legendDisplay": "floating", "showXAxisLabels": True,
        "showYAxisLabels": True, "isSynced": True, "xAxisVal": "timestamp"}


def layout_dict(bundle: ExportBundle) -> dict:
    """The layout as a dict (panel ids follow Foxglove's ``Type!id`` convention)."""
    ins = [_ins_name_ok(n) for n in bundle.solutions]
    err_keys = list(bundle.errors.values) if bundle.errors is not None else []
    sig_keys = list(bundle.sigma.values) if bundle.sigma is not None else []
    config = {
        "map!truth": {"center": None, "disabledTopics": [], "followTopic": "/truth/fix",
                      "layer": "map", "topicColors": {"/truth/fix": _COLORS[0],
                                                      **{f"/ins/{n}/fix": _COLORS[1 + i]
                                                         for i, n in enumerate(ins)}},
                      "zoomLevel": 12},
        "3D!body": {"followTf": "truth", "followMode": "follow-pose", "scene": {},
                    "transforms": {}, "layers": {},
                    "topics": {"/truth/pose": {"visible": True},
                               **{f"/ins/{n}/pose": {"visible": True} for n in ins}}},
        "Plot!errors": _plot("error states (SI)",
                             [(f"/error/state.{k}", k) for k in err_keys]
                             or [("/truth/state.alt_m", "truth alt_m")]),
        "Plot!sigma": _plot("1-sigma (SI)", [(f"/error/sigma.{k}", k) for k in sig_keys]
                            or [("/truth/state.v_d_mps", "truth v_d_mps")]),
        "Plot!attitude": _plot("attitude (deg)",
                               [(f"/truth/state.{a}_deg", f"truth {a}") for a in ("roll", "pitch", "yaw")]
                               + [(f"/ins/{n}/state.{a}_deg", f"{n} {a}") for n in ins
                                  for a in ("roll", "pitch", "yaw")]),
        "Plot!imu": _plot("IMU", [(f"/imu.gyro_{a}_rps", f"gyro {a} rad/s") for a in "xyz"]
                          + [(f"/imu.accel_{a}_mps2", f"accel {a} m/s^2") for a in "xyz"]),
        "RosOut!segments": {"searchTerms": [], "minLogLevel": 1, "topicToRender": "/log"},
        "RawMessages!truth": {"topicPath": "/truth/state", "diffEnabled": False,
                              "diffMethod": "custom", "diffTopicPath": "", "showFullMessageForDiff": False},
    }
    layout = {
        "direction": "row", "splitPercentage": 40,
        "first": {"direction": "column", "splitPercentage": 60,
                  "first": "map!truth", "second": "3D!body"},
        "second": {"direction": "column", "splitPercentage": 70,
                   "first": {"direction": "row", "splitPercentage": 50,
                             "first": {"direction": "column", "first": "Plot!errors",
                                       "second": "Plot!sigma"},
                             "second": {"direction": "column", "first": "Plot!attitude",
                                        "second": "Plot!imu"}},
                   "second": {"direction": "row", "first": "RosOut!segments",
                              "second": "RawMessages!truth"}},
    }
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0}, "layout": layout}


def write_layout(bundle: ExportBundle, path: str | os.PathLike) -> Path:
    """Write ``foxglove_layout.json`` atomically; returns the path."""
    return write_bytes_atomic(path, json.dumps(layout_dict(bundle), indent=2).encode())

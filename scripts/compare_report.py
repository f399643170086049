#!/usr/bin/env python3
"""Writes the self-contained HTML report of `dualspec compare` (docs/smoother.md).

usage: compare_report.py --data report.json --out report.html

report.json is what the compare command hands over (estimation/smoother/compare.cc,
ComparisonReportJson): per mode (ekf, window, batch) the position of I in T at 10 Hz with its
1-sigma, the ground truth at the same times (when the dataset has it), the times of the VO rows
each mode accepted per stream, and the metrics table.

The page has the metrics table, then per axis the position of every mode against the ground truth
with the VO rows of each stream marked (as in the thesis' figures), then per axis the error of
every mode against time with its 3-sigma band. Plots are PNGs drawn by matplotlib and embedded as
base64, so the page opens offline. Exit codes: 0 written, 2 bad input, 3 matplotlib missing.
"""
import html
import sys

import report_common

plt = report_common.import_pyplot("compare_report.py")
import numpy as np  # noqa: E402  (after matplotlib, which brings it)

COLOURS = {"ekf": "#d62728", "window": "#ff7f0e", "batch": "#1f77b4", "truth": "#000000"}
STREAMS = [("vo0 (visible)", "#2ca02c"), ("vo1 (thermal)", "#9467bd")]
AXES = "xyz"


def png(fig):
    return report_common.embedded_png(fig, dpi=80)


def array(rows):
    return np.array([[np.nan] * 3 if r is None else [np.nan if v is None else v for v in r]
                     for r in rows], dtype=float).reshape(-1, 3)


def position_plot(modes, axis, has_truth):
    fig, ax = plt.subplots(figsize=(10, 3))
    truth_drawn = False
    for m in modes:
        t = np.array(m["t"], dtype=float)
        p = array(m["position"])
        ax.plot(t, p[:, axis], color=COLOURS.get(m["name"], "grey"), lw=1, label=m["name"])
        if has_truth and not truth_drawn:
            g = array(m["ground_truth"])
            ax.plot(t, g[:, axis], color=COLOURS["truth"], lw=1, ls="--", label="ground truth")
            truth_drawn = True
    # VO rows accepted by the batch smoother (or the last mode), per stream, along the bottom.
    lo, hi = ax.get_ylim()
    ref = modes[-1]
    for s, (label, colour) in enumerate(STREAMS):
        times = ref["vo_accepted"][s] if s < len(ref["vo_accepted"]) else []
        if times:
            y = lo + (0.03 + 0.04 * s) * (hi - lo)
            ax.plot(times, [y] * len(times), "|", color=colour, ms=6, label=label)
    ax.set_xlabel("time since the first IMU sample [s]")
    ax.set_ylabel(f"p_T_I {AXES[axis]} [m]")
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    return png(fig)


def error_plot(modes, axis):
    fig, ax = plt.subplots(figsize=(10, 3))
    for m in modes:
        t = np.array(m["t"], dtype=float)
        e = array(m["position"])[:, axis] - array(m["ground_truth"])[:, axis]
        s = array(m["sigma_position"])[:, axis]
        colour = COLOURS.get(m["name"], "grey")
        ax.plot(t, e, color=colour, lw=1, label=f"{m['name']} error")
        ax.fill_between(t, -3 * s, 3 * s, color=colour, alpha=0.12, lw=0,
                        label=f"{m['name']} 3 sigma")
    ax.set_xlabel("time since the first IMU sample [s]")
    ax.set_ylabel(f"error {AXES[axis]} [m]")
    finite = [abs(v) for m in modes for v in
              (array(m["position"])[:, axis] - array(m["ground_truth"])[:, axis])
              if np.isfinite(v)]
    if finite:
        limit = float(np.percentile(finite, 99)) * 3 + 1e-3
        ax.set_ylim(-limit, limit)
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    return png(fig)


def table(rows):
    head = ("<tr><th>mode</th><th>ATE position RMS [m]</th><th>ATE rotation RMS [deg]</th>"
            "<th>RPE 1 s [m]</th><th>RPE 10 s [m]</th><th>NEES (15 dof)</th>"
            "<th>runtime [s]</th></tr>")

    def cell(v, f):
        return "n/a" if v is None else f.format(v)

    body = "".join(
        f"<tr class=\"mode\"><td>{html.escape(r['mode'])}</td>"
        f"<td>{cell(r['ate_position_m'], '{:.4f}')}</td>"
        f"<td>{cell(r['ate_rotation_deg'], '{:.3f}')}</td>"
        f"<td>{cell(r['rpe_1s_m'], '{:.4f}')}</td><td>{cell(r['rpe_10s_m'], '{:.4f}')}</td>"
        f"<td>{cell(r['nees'], '{:.2f}')}</td><td>{cell(r['runtime_s'], '{:.3f}')}</td></tr>"
        for r in rows)
    return f'<table id="metrics">{head}{body}</table>'


def build_html(data):
    modes = data["modes"]
    has_truth = bool(data["has_ground_truth"])
    rows = data["rows"]
    if not modes:
        raise ValueError("no mode to plot")
    parts = ["<!DOCTYPE html><html><head><meta charset=\"utf-8\">",
             "<title>dualspec compare</title><style>",
             "body{font-family:sans-serif;margin:20px;max-width:1000px}",
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px}",
             "img.plot{display:block;margin:6px 0}</style></head><body>",
             "<h1>EKF, window and batch smoother</h1>",
             "<h2>Metrics</h2>", table(rows),
             "<p>ATE without alignment (T is the target frame); RPE: translation RMS of the "
             "relative pose over 1 s and 10 s; NEES: mean over the covariance samples; runtime: "
             "wall clock of the mode (the smoothers without the EKF they start from).</p>",
             '<h2 id="positions">Position against ground truth, VO rows marked</h2>']
    for axis in range(3):
        parts.append(position_plot(modes, axis, has_truth))
    if has_truth:
        parts.append('<h2 id="errors">Position error with 3-sigma bands</h2>')
        for axis in range(3):
            parts.append(error_plot(modes, axis))
    parts.append("</body></html>\n")
    return "".join(parts)


if __name__ == "__main__":
    sys.exit(report_common.report_main("compare_report.py", __doc__.splitlines()[0], build_html))

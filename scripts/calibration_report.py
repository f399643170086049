#!/usr/bin/env python3
"""Writes the self-contained HTML report of `dualspec calibrate` (docs/calibration.md).

usage: calibration_report.py --data report.json --out report.html

report.json is what the calibrate command hands over (calib/dualspec/outputs.cc, ReportJson):
per camera the intrinsics with sigma, corner residuals, per-image RMS, coverage and
projection-uncertainty grids; the extrinsic with sigma; every image with its status.

The page has, per camera: the residual scatter and histogram, per-image RMS bars with rejected
images marked, the coverage heat map and the projection-uncertainty map; then the tables of
results and images. Plots are PNGs drawn by matplotlib and embedded as base64, so the page opens
offline. Exit codes: 0 written, 2 bad input, 3 matplotlib missing.
"""
import html
import math
import sys

import report_common

plt = report_common.import_pyplot("calibration_report.py")
import numpy as np  # noqa: E402  (after matplotlib, which brings it)

COLOURS = {"used": "#1f77b4", "rejected": "#d62728", "inlier": "#1f77b4", "outlier": "#d62728"}


def png(fig):
    return report_common.embedded_png(fig, dpi=90)


def grid(entry):
    """x, y and the values of an ImageGridMap, null entries as NaN."""
    values = np.array(
        [[math.nan if v is None else v for v in row] for row in entry["values"]], dtype=float
    )
    return np.array(entry["x"], dtype=float), np.array(entry["y"], dtype=float), values


def grid_extent(x, y, width, height):
    # Cells tile the image; pixel (0,0) is the centre of the top-left pixel.
    return (-0.5, width - 0.5, height - 0.5, -0.5)


def residual_plots(camera):
    dx = np.array([math.nan if v is None else v for v in camera["residuals"]["dx"]], dtype=float)
    dy = np.array([math.nan if v is None else v for v in camera["residuals"]["dy"]], dtype=float)
    inlier = np.array(camera["residuals"]["inlier"], dtype=bool)
    fig, (scatter, hist) = plt.subplots(1, 2, figsize=(10, 4.2))
    scatter.scatter(dx[inlier], dy[inlier], s=3, alpha=0.4, color=COLOURS["inlier"],
                    label=f"inliers ({inlier.sum()})")
    if (~inlier).any():
        scatter.scatter(dx[~inlier], dy[~inlier], s=14, marker="x", color=COLOURS["outlier"],
                        label=f"outliers ({(~inlier).sum()})")
    limit = 4.0 * max(camera["noise_sigma_px"], 1e-6)
    if inlier.any():
        limit = max(limit, 1.1 * float(np.nanmax(np.abs(np.concatenate([dx[inlier], dy[inlier]])))))
    scatter.set_xlim(-limit, limit)
    scatter.set_ylim(limit, -limit)  # image y down
    scatter.set_aspect("equal")
    scatter.set_xlabel("residual x (px)")
    scatter.set_ylabel("residual y (px)")
    scatter.set_title(f"{camera['label']}: corner residuals")
    scatter.legend(loc="upper right", fontsize=8)
    scatter.grid(alpha=0.3)
    both = np.concatenate([dx[inlier], dy[inlier]])
    both = both[np.isfinite(both)]
    if both.size:
        hist.hist(both, bins=60, density=True, color=COLOURS["inlier"], alpha=0.7,
                  label="inlier x and y")
        sigma = camera["noise_sigma_px"]
        if sigma > 0:
            t = np.linspace(-limit, limit, 200)
            hist.plot(t, np.exp(-0.5 * (t / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi)),
                      color="black", label=f"Gaussian, sigma {sigma:.3f} px")
    hist.set_xlabel("residual (px)")
    hist.set_ylabel("density")
    hist.set_title(f"{camera['label']}: residual histogram")
    hist.legend(fontsize=8)
    hist.grid(alpha=0.3)
    return png(fig)


def image_rms_plot(camera, images):
    rows = [i for i in images if i["camera"] == camera["camera"] and i["status"] != "not_found"]
    fig, ax = plt.subplots(figsize=(10, 3.2))
    if rows:
        x = np.arange(len(rows))
        rms = [i["rms_px"] or 0.0 for i in rows]
        colours = [COLOURS["used"] if i["status"] == "used" else COLOURS["rejected"] for i in rows]
        ax.bar(x, rms, color=colours)
        for xi, image in zip(x, rows):
            if image["status"] == "used" and image["inliers"] < image["corners"]:
                ax.text(xi, rms[xi], str(image["corners"] - image["inliers"]), ha="center",
                        va="bottom", fontsize=7, color=COLOURS["outlier"])
        if len(rows) <= 60:
            ax.set_xticks(x)
            ax.set_xticklabels([i["stem"] for i in rows], rotation=90, fontsize=7)
    ax.set_ylabel("RMS (px)")
    ax.set_title(f"{camera['label']}: RMS per image (red: rejected; numbers: outlier corners)")
    ax.grid(axis="y", alpha=0.3)
    return png(fig)


def map_plots(camera, range_m):
    panels = [("coverage", "boards covering each cell", "viridis")]
    panels.append(("projection_sigma", f"projection sigma at {range_m:g} m (px)", "magma"))
    if "projection_sigma_via_extrinsic" in camera:
        panels.append(("projection_sigma_via_extrinsic",
                       f"via T_C1_C0, point fixed in C0 at {range_m:g} m (px)", "magma"))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.4 * len(panels), 3.8),
                             layout="constrained")
    for ax, (key, title, cmap) in zip(np.atleast_1d(axes), panels):
        x, y, values = grid(camera[key])
        finite = values[np.isfinite(values)]
        # The image corners, beyond the boards, extrapolate far more uncertainty than the rest:
        # clip the colour scale there so the covered region shows its structure.
        vmax = float(np.percentile(finite, 90)) if key != "coverage" and finite.size else None
        shown = ax.imshow(values, extent=grid_extent(x, y, camera["width"], camera["height"]),
                          cmap=cmap, interpolation="nearest", vmax=vmax)
        fig.colorbar(shown, ax=ax, shrink=0.9, extend="max" if vmax else "neither")
        if key != "coverage" and finite.size > 4 and finite.max() > finite.min():
            levels = np.unique(np.percentile(finite, [10, 30, 50, 70, 90]))
            lines = ax.contour(x, y, values, colors="white", linewidths=0.6, levels=levels)
            ax.clabel(lines, fontsize=6, fmt="%.3g")
        ax.set_title(f"{camera['label']}: {title}", fontsize=9)
        ax.set_xlabel("x (px)")
        ax.set_ylabel("y (px)")
    return png(fig)


def fmt(value, digits=4):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}" if abs(value) < 1e-3 and value != 0 else f"{value:.{digits}f}"


def results_table(camera):
    rows = "".join(
        f"<tr><td>{html.escape(name)}</td><td>{fmt(value, 5)}</td><td>{fmt(sigma, 5)}</td></tr>"
        for name, value, sigma in zip(camera["param_names"], camera["params"], camera["sigma"])
    )
    summary = (
        f"views used {camera['num_views_used']} of {camera['num_views_found']} found, "
        f"{camera['num_corners_used']} corners, {camera['num_outliers']} outliers, "
        f"RMS {camera['rms_px']:.3f} px, corner noise {camera['noise_sigma_px']:.3f} px"
    )
    return (
        f'<h3>{html.escape(camera["label"])} ({camera["width"]}x{camera["height"]})</h3>'
        f"<p>{html.escape(summary)}</p>"
        f'<table class="results" id="results-{html.escape(camera["label"])}">'
        "<tr><th>parameter</th><th>value</th><th>1-sigma</th></tr>"
        f"{rows}</table>"
    )


def extrinsic_table(extrinsic):
    names = ["x", "y", "z"]
    rows = "".join(
        f"<tr><td>rotation {n}</td><td>{fmt(v)} deg</td><td>{fmt(s)} deg</td></tr>"
        for n, v, s in zip(names, extrinsic["rotation_vector_deg"], extrinsic["rotation_sigma_deg"])
    )
    rows += "".join(
        f"<tr><td>translation {n}</td><td>{fmt(1000 * v, 3)} mm</td><td>{fmt(s, 3)} mm</td></tr>"
        for n, v, s in zip(names, extrinsic["translation_m"], extrinsic["translation_sigma_mm"])
    )
    matrix = "<br>".join(
        "[" + ", ".join(f"{v: .6f}" for v in row) + "]" for row in extrinsic["T_C1_C0"]
    )
    return (
        "<h3>Extrinsic T_C1_C0 (thermal from visible)</h3>"
        f"<p class=\"matrix\">{matrix}</p>"
        '<table class="results" id="extrinsic">'
        "<tr><th>component</th><th>value</th><th>1-sigma</th></tr>"
        f"{rows}</table>"
        "<p>Rotation: rotation vector of R_C1_C0; its sigma is of a perturbation on the right, "
        "R_true = R_est Exp(phi), in C0 axes.</p>"
    )


def images_table(images):
    label = {0: "visible", 1: "thermal"}
    rows = "".join(
        f'<tr class="{i["status"]}"><td>{html.escape(i["stem"])}</td><td>{label[i["camera"]]}</td>'
        f"<td>{i['status']}</td><td>{html.escape(i['reason'])}</td><td>{i['inliers']}/{i['corners']}"
        f"</td><td>{fmt(i['coverage'], 2)}</td><td>{fmt(i['rms_px'], 3) if i['rms_px'] else '-'}</td>"
        f"<td>{'yes' if i['flipped_180'] else ''}</td></tr>"
        for i in images
    )
    return (
        '<table id="images"><tr><th>stem</th><th>camera</th><th>status</th><th>reason</th>'
        "<th>inliers/corners</th><th>coverage</th><th>RMS (px)</th><th>turned 180</th></tr>"
        f"{rows}</table>"
    )


STYLE = """
body { font-family: sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.6em; text-align: left; }
th { background: #eee; }
tr.rejected td, tr.not_found td { color: #a00; }
img.plot { display: block; margin: 0.5em 0 1.5em 0; max-width: 100%; }
.warning { background: #fff3cd; border: 1px solid #e0c060; padding: 0.5em; }
.matrix { font-family: monospace; }
"""


def build_html(data):
    parts = [
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\">",
        "<title>dualspec calibration report</title>",
        f"<style>{STYLE}</style></head><body>",
        "<h1>dualspec calibration report</h1>",
    ]
    board = data["board"]
    parts.append(
        "<p>"
        + html.escape(
            f"Board {board['cols']}x{board['rows']} inner corners, "
            f"{1000 * board['square_size']:g} mm squares; model {data['model']}; robust loss "
            f"{data['robust_loss']} ({data['robust_loss_px']:g} px); outlier k {data['outlier_k']:g}; "
            f"{data['num_pairs_used']} pairs; residual variance {data['residual_variance']:.3f} "
            f"({data['num_residuals']} residuals, {data['num_parameters']} parameters); "
            f"{data['outlier_rounds']} rounds, {data['solve_seconds']:.2f} s"
        )
        + "</p>"
    )
    for warning in data["warnings"]:
        parts.append(f'<p class="warning">{html.escape(warning)}</p>')
    parts.append("<h2>Results</h2>")
    for camera in data["cameras"]:
        parts.append(results_table(camera))
    if data["has_extrinsic"]:
        parts.append(extrinsic_table(data["extrinsic"]))
    for camera in data["cameras"]:
        parts.append(f"<h2>{html.escape(camera['label'])} camera</h2>")
        parts.append(residual_plots(camera))
        parts.append(image_rms_plot(camera, data["images"]))
        parts.append(map_plots(camera, data["uncertainty_range_m"]))
    parts.append("<h2>Images</h2>")
    parts.append(images_table(data["images"]))
    parts.append("</body></html>")
    return "\n".join(parts)


if __name__ == "__main__":
    sys.exit(report_common.report_main("calibration_report.py", __doc__.splitlines()[0],
                                       build_html))

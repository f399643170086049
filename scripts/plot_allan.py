#!/usr/bin/env python3
"""Plots the Allan deviation written by `dualspec imu-noise` (allan.csv) into a PNG.

usage: plot_allan.py --csv OUT/allan.csv --out OUT/allan.png \
           [--gyro N K B] [--accel N K B]

One panel per sensor: the three axes' deviations with their 1-sigma band, the fitted model,
the white-noise line N/sqrt(tau) (slope -1/2, read at tau = 1 s) and the random-walk line
K sqrt(tau/3) (slope +1/2, read at tau = 3 s), and the bias-instability floor 0.664 B.
Exits 3 when matplotlib is missing (the command then says the plot was skipped), 2 on a bad
allan.csv. See docs/imu-noise.md.
"""
import argparse
import math
import sys

from report_common import BAD_INPUT, import_pyplot


def read_table(path):
    """Rows of floats, '#' lines skipped; 11 columns as `dualspec imu-noise` writes them."""
    rows = []
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            fields = line.split(",")
            if len(fields) != 11:
                raise ValueError(f"{path}:{number}: expected 11 fields, got {len(fields)}")
            rows.append([float(x) for x in fields])
    if not rows:
        raise ValueError(f"{path}: no data rows")
    return rows


def panel(ax, tau, curves, rel, model, names, units, figures, title):
    unit, n_unit, k_unit = units
    for curve, name in zip(curves, names):
        ax.loglog(tau, curve, marker=".", linewidth=1.0, label=name)
        lo = [c * (1.0 - min(r, 0.95)) for c, r in zip(curve, rel)]
        hi = [c * (1.0 + r) for c, r in zip(curve, rel)]
        ax.fill_between(tau, lo, hi, alpha=0.15)
    ax.loglog(tau, model, color="black", linewidth=1.2, label="fitted model")
    if figures is not None:
        n, k, b = figures
        if n > 0:
            ax.loglog(tau, [n / math.sqrt(t) for t in tau], "--", color="tab:gray",
                      linewidth=1.0, label=f"N = {n:.3g} {n_unit} (slope -1/2, at τ = 1 s)")
            ax.plot([1.0], [n], "o", color="tab:gray")
        if k > 0:
            ax.loglog(tau, [k * math.sqrt(t / 3.0) for t in tau], ":", color="tab:gray",
                      linewidth=1.2, label=f"K = {k:.3g} {k_unit} (slope +1/2, at τ = 3 s)")
            ax.plot([3.0], [k], "s", color="tab:gray")
        if b > 0:
            ax.axhline(0.664 * b, color="tab:olive", linewidth=0.8,
                       label=f"B = {b:.3g} {unit} (floor 0.664 B)")
    ax.set_title(title)
    ax.set_xlabel("cluster time τ [s]")
    ax.set_ylabel(f"Allan deviation σ(τ) [{unit}]")
    ax.grid(True, which="both", linewidth=0.3)
    ax.legend(fontsize=7)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--csv", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--gyro", nargs=3, type=float, metavar=("N", "K", "B"))
    parser.add_argument("--accel", nargs=3, type=float, metavar=("N", "K", "B"))
    args = parser.parse_args()
    plt = import_pyplot("plot_allan.py")
    try:
        rows = read_table(args.csv)
    except (OSError, ValueError) as error:
        print(f"plot_allan.py: {error}", file=sys.stderr)
        return BAD_INPUT
    column = list(zip(*rows))
    tau, rel = column[0], column[8]
    fig, (ax_g, ax_a) = plt.subplots(1, 2, figsize=(13, 5.5))
    panel(ax_g, tau, column[2:5], rel, column[9], ("gx", "gy", "gz"),
          ("rad/s", "rad/s/√Hz", "rad/s²/√Hz"), args.gyro,
          "gyroscope")
    panel(ax_a, tau, column[5:8], rel, column[10], ("ax", "ay", "az"),
          ("m/s²", "m/s²/√Hz", "m/s³/√Hz"), args.accel,
          "accelerometer")
    fig.suptitle("Allan deviation (overlapping), bands: 1σ estimator uncertainty")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())

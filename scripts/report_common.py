"""Pieces shared by the dualspec report scripts (calibration_report.py, compare_report.py,
plot_allan.py): exit codes, matplotlib without a display, figures embedded as PNG, and the
--data report.json --out report.html entry point.

The scripts are run by path (io/report_script.cc), so this module is found beside them, in
scripts/ of a checkout or share/dualspec of an install.
"""
import argparse
import base64
import io
import json
import sys

BAD_INPUT = 2
NO_MATPLOTLIB = 3


def import_pyplot(script):
    """matplotlib.pyplot on the Agg backend; exits NO_MATPLOTLIB with a hint if matplotlib is
    missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as error:  # Debian: apt-get install python3-matplotlib
        print(f"{script}: matplotlib is not available ({error}); install python3-matplotlib",
              file=sys.stderr)
        sys.exit(NO_MATPLOTLIB)
    return plt


def embedded_png(fig, dpi):
    """The figure as an <img class="plot"> tag holding its PNG; closes the figure."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f'<img class="plot" alt="plot" src="data:image/png;base64,{data}">'


def report_main(script, description, build_page):
    """Reads --data (JSON), writes build_page(data) to --out; a file that cannot be read or a
    page that cannot be built from it (build_page raises KeyError, TypeError or ValueError) exits
    BAD_INPUT naming the file, and nothing is written."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--data", required=True, help="report.json handed over by the command")
    parser.add_argument("--out", required=True, help="the HTML file to write")
    args = parser.parse_args()
    try:
        with open(args.data, encoding="utf-8") as f:
            data = json.load(f)
        page = build_page(data)
    except (OSError, ValueError, KeyError, TypeError) as error:
        print(f"{script}: {args.data}: {error}", file=sys.stderr)
        return BAD_INPUT
    with open(args.out, "w", encoding="utf-8") as f:
        f.write(page)
    return 0

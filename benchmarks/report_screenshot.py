"""The README's picture of the reproduce report (docs/report.png), taken by headless Chromium.

    PYTHONPATH=src python benchmarks/report_screenshot.py [--report DIR] [--out docs/report.png]

Without ``--report`` it runs ``quadfdd reproduce`` into a temporary folder first (the README's first
command), so the picture shows what that command writes today. The top of the page (verdict cards,
the evaluation's cards, the contents) is captured at the page column's width, 1,100 px.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the page column (quadfdd.report.check.COLUMN_PX) by the height of the cards and the contents
SIZE = (1100, 1250)


def screenshot(page: Path, out: Path, size=SIZE) -> None:
    """A PNG of the top `size` (width, height in px) of `page`, drawn by headless Chromium."""
    from quadfdd.report.check import chromium

    browser = chromium()
    if browser is None:
        sys.exit("no headless Chromium on PATH (apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="quadfdd-chromium-") as profile:
        subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                        f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
                        "--virtual-time-budget=10000", f"--screenshot={out.resolve()}", page.resolve().as_uri()],
                       check=True, capture_output=True, timeout=300)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", type=Path, default=None, help="An existing reproduce report folder.")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "report.png")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="quadfdd-report-") as tmp:
        report = args.report
        if report is None:
            report = Path(tmp) / "report"
            subprocess.run([sys.executable, "-m", "quadfdd", "reproduce", "--out", str(report), "-q"], check=True,
                           stdout=subprocess.DEVNULL)
        screenshot(report / "index.html", args.out)
    print(f"wrote {args.out} ({SIZE[0]} x {SIZE[1]} px) from {report / 'index.html'}")


if __name__ == "__main__":
    main()

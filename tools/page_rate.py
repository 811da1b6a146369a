"""The live page's images a second per camera over 20 s (issue 32, done-when 1), measured
on the page: ``headd run`` on the simulator (cameras.publish_hz 2, the default) and
``headd web`` on it as real processes on loopback, the page open in headless chromium at
1280x900, asking for the camera's rate.

    python tools/page_rate.py             # JSON on stdout: shown and arrived per camera
    python tools/page_rate.py --seconds 5
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from headd.web.browser import headless_chromium  # noqa: E402
from tests.headd.web.conftest import close, serve_head, until  # noqa: E402

MEASURED = """const t0 = arguments[0], out = {};
for (const side of ["left", "right"]) {
  const shown = headd.shown[side].filter((t) => t >= t0);
  const came = headd.arrivals[side].filter((t) => t >= t0);
  const gaps = shown.slice(1).map((t, i) => t - shown[i]).sort((a, b) => a - b);
  const rate = (ts) => (ts.length - 1) * 1000 / (ts[ts.length - 1] - ts[0]);
  out[side] = {shown_per_s: +rate(shown).toFixed(2), arrived_per_s: +rate(came).toFixed(2),
               median_gap_ms: gaps[gaps.length >> 1], max_gap_ms: gaps[gaps.length - 1],
               page_shows: document.getElementById(side + "-rate").textContent,
               size: [headd.meta[side].width, headd.meta[side].height]};
}
return out;"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        served = serve_head(Path(tmp), publish_hz=2.0)
        browser = headless_chromium(1280, 900)
        try:
            browser.get(f"{served.url}?token={served.token}")
            until(lambda: browser.execute_script(
                "return headd.shown.left.length > 10 && headd.shown.right.length > 10"), 30,
                "the images come")
            t0 = browser.execute_script("return Date.now();")
            time.sleep(args.seconds)
            result = browser.execute_script(MEASURED, t0)
        finally:
            browser.quit()
            close(served)
    print(json.dumps({"seconds": args.seconds, **result}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

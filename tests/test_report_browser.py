"""report.html of a small study in a real browser (headless Chromium): every figure decodes
with a non-zero size, has its caption and alt text, the movies are there, and the page logs no
console error. Skips, saying why, when Chromium is not installed (``.ci/run`` installs it).

Set ``HOPPERFLOW_SCREENSHOT=path.png`` to keep a screenshot of the page."""

import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from hopperflow.io.particles import ParticleSet
from hopperflow.io.vtk import SnapshotSeries
from hopperflow.present.report import write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="headless Chromium not found: install the Debian package 'chromium' "
    "(apt-get install -y chromium; .ci/run does) to run the report's browser test",
)

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
]

# runs before the report's own content: records console errors and uncaught exceptions, then,
# at the load event (every image decoded), writes the checks into <pre id="hf-result">
PROBE = """<script>
window.__hf = {errors: []};
const _err = console.error.bind(console);
console.error = (...a) => { window.__hf.errors.push(a.map(String).join(' ')); _err(...a); };
window.addEventListener('error', e => window.__hf.errors.push('uncaught: ' + (e.message || e.type)), true);
window.addEventListener('unhandledrejection', e => window.__hf.errors.push('rejection: ' + e.reason));
window.addEventListener('load', () => {
  // at the load event every <img> has been fetched and decoded (complete, natural size known)
  const out = [...document.querySelectorAll('figure')].map(f => {
    const img = f.querySelector('img');
    const cap = f.querySelector('figcaption');
    return {decoded: img.complete && img.naturalWidth > 0, w: img.naturalWidth, h: img.naturalHeight,
            shown_w: img.width, alt: img.getAttribute('alt') || '', caption: cap ? cap.textContent : '',
            mime: (img.getAttribute('src') || '').slice(0, 20)};
  });
  const pre = document.createElement('pre');
  pre.id = 'hf-result';
  pre.textContent = JSON.stringify({figures: out, errors: window.__hf.errors,
                                    n_img: document.images.length});
  document.body.appendChild(pre);
});
</script>"""


def _chromium(args, tmp_path, timeout=120):
    profile = tmp_path / f"profile{len(list(tmp_path.glob('profile*')))}"
    cmd = [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def _small_study(tmp_path):
    from test_report import fake_case

    rng = np.random.default_rng(0)
    cases = []
    for ratio, steady in [(5, True), (8, True), (10, True), (15, False), (20, False)]:
        name = f"Dd{ratio}"
        s = fake_case(tmp_path / "cases" / name, ratio, steady, rng)
        cases.append({"name": name, "kind": "series", "diameter_ratio": ratio, "scenario": s.to_dict()})
        if ratio in (10, 20):  # snapshots for the report's movies
            ser = SnapshotSeries(tmp_path / "cases" / name / "snapshots")
            for k in range(4):
                n = 400 - 60 * k
                pos = rng.uniform(-1, 1, (n, 3)) * [2.5, 0.2, 1.0] + [0, 0, 0.5 - 0.3 * k]
                ser.add(
                    k * 100,
                    0.5 * k,
                    ParticleSet(pos, np.full(n, 1.0 / ratio), np.full(n, 3000.0), rng.normal(0, 1, (n, 3))),
                )
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "browser", "cases": cases}))
    html, _ = write_report(tmp_path)
    return html


def test_report_in_headless_chromium(tmp_path):
    html = _small_study(tmp_path)
    text = html.read_text()
    probed = tmp_path / "probed.html"
    probed.write_text(text.replace("<head>", "<head>" + PROBE, 1))
    r = _chromium(
        ["--virtual-time-budget=10000", "--enable-logging=stderr", "--v=0", "--dump-dom", probed.as_uri()], tmp_path
    )
    m = re.search(r'<pre id="hf-result">(.*?)</pre>', r.stdout, re.S)
    assert m, f"no result from the page (rc {r.returncode}, {len(r.stdout)} bytes of DOM): {r.stderr[-1500:]}"
    res = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&").replace("&lt;", "<").replace("&gt;", ">"))
    figs = res["figures"]
    assert len(figs) >= 6 and res["n_img"] == len(figs)
    for f in figs:
        assert f["decoded"] and f["w"] > 0 and f["h"] > 0 and f["shown_w"] > 0, f
        assert len(f["alt"]) > 20 and len(f["caption"]) > 20, f
    assert sum(f["mime"].startswith("data:image/gif") for f in figs) == 2  # D/d = 10 and 20 movies
    assert res["errors"] == [], res["errors"]
    console = [ln for ln in r.stderr.splitlines() if "CONSOLE" in ln and ("error" in ln.lower() or "Uncaught" in ln)]
    assert console == [], console
    shot = tmp_path / "report.png"
    r = _chromium([f"--screenshot={shot}", "--window-size=1100,2600", html.as_uri()], tmp_path)
    assert shot.is_file() and shot.stat().st_size > 10_000, r.stderr[-2000:]
    keep = os.environ.get("HOPPERFLOW_SCREENSHOT")
    if keep:
        shutil.copy(shot, keep)

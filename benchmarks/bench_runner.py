"""Speed of the benchmark runner: its own overhead, `showme demo`, and the whole `--preset bench` grid.

1. Overhead: a grid of trivial cells (each returns at once) through the results store and each
   executor (inline, local process pool, and ray when installed); prints cells per second.
2. `showme demo` end to end (generation, stage 1, stage 2, scores, report), in a fresh folder.
3. With --grid: `showme bench` on the synthetic `--preset bench` dataset (generated into
   bench_data/synth_bench when missing) with the default grid (gt,sfm,hand-fixed,hybrid x vh,fdr,sdf);
   prints the wall time and the time per cell kind. Hours on 2 cores; --grid-sequences N limits it.
4. The HTML report of the last grid (or the demo's) opened in headless chromium: a screenshot,
   checked not blank, and the count of images that loaded.

Run: .venv/bin/python benchmarks/bench_runner.py [--cells 300] [--no-demo] [--grid] [--grid-sequences N]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def noop_cells(n: int):
    from showme.bench.grid import Cell, settings_hash

    return [Cell("noop", f"seq{i:05d}", "", "none", None, {"value": i}, settings_hash({"value": i}))
            for i in range(n)]


def overhead(n: int) -> None:
    from showme.bench.runner import run_cells
    from showme.bench.store import ResultsStore

    print(f"1. Runner overhead: {n} trivial cells (store writes included)")
    executors = ["inline", "local"]
    try:
        import ray  # noqa: F401

        executors.append("ray")
    except ImportError:
        print("   (ray not installed: pip install 'showme[ray]' to time it)")
    for ex in executors:
        with tempfile.TemporaryDirectory() as d:
            store = ResultsStore(d)
            t0 = time.time()
            s = run_cells(noop_cells(n), store, d, executor=ex, workers=2, live=False)
            dt = time.time() - t0
            assert s["ran"] == n and len(store.cells(status="ok")) == n
            t1 = time.time()
            again = run_cells(noop_cells(n), store, d, executor=ex, workers=2, live=False)
            dt_resume = time.time() - t1
            print(f"   {ex:7s}: {n / dt:7.1f} cells/s ({dt:.1f} s, executor start-up included); "
                  f"a rerun with everything done checks {again['reused']} cells in {dt_resume:.2f} s")


def demo() -> Path:
    out = Path(tempfile.mkdtemp(prefix="showme_demo_"))
    print(f"\n2. showme demo (default settings) -> {out}")
    t0 = time.time()
    res = subprocess.run([sys.executable, "-m", "showme", "demo", "--out", str(out)], capture_output=True, text=True)
    dt = time.time() - t0
    if res.returncode != 0:
        print(res.stderr[-3000:])
        raise SystemExit("showme demo failed")
    print(f"   showme demo: {dt:.0f} s wall on this machine (target: under 300 s on 2 cores)")
    for line in res.stdout.splitlines():
        if line.strip().startswith(("gt ", "sfm ", "hand-fixed ", "hybrid ", "gt+", "sfm+", "hand-fixed+", "hybrid+", "Headline")):
            print("   " + line.strip())
    return out / "run" / "report" / "index.html"


def grid(sequences: int | None) -> Path:
    from showme.bench.grid import BenchConfig
    from showme.bench.runner import run_bench
    from showme.bench.store import ResultsStore
    from showme.report.build import write_report

    data = ROOT / "bench_data" / "synth_bench"
    if not data.is_dir():
        print(f"   generating the bench preset into {data}")
        subprocess.run([sys.executable, "-m", "showme", "synth", str(data), "--preset", "bench"], check=True)
    ids = sorted(p.name for p in data.iterdir() if p.is_dir())
    ids = ids[:sequences] if sequences else ids
    run_dir = ROOT / "bench_data" / "runs" / f"grid_{len(ids)}"
    print(f"\n3. showme bench on --preset bench ({len(ids)} sequences) -> {run_dir}")
    t0 = time.time()
    s = run_bench(BenchConfig(str(data), sequences=ids), run_dir)
    dt = time.time() - t0
    cells = ResultsStore(run_dir).cells()
    print(f"   {s['cells']} cells ({s['reused']} reused from an earlier run, {s['ran']} run, {s['failed']} failed) "
          f"in {dt:.0f} s wall")
    by = {}
    for c in cells:
        key = c["poses_method"] if c["kind"] == "poses" else c["recon_method"]
        by.setdefault((c["kind"], key), []).append(c["wall_s"] or 0.0)
    for (kind, key), ts in sorted(by.items()):
        print(f"   {kind:5s} {key:10s}: {len(ts)} cells, {sum(ts) / len(ts):6.1f} s per cell")
    return write_report(run_dir, "html,md")["html"]


def browser(page: Path) -> None:
    import re

    import numpy as np
    from PIL import Image

    from showme.report.browser import find_browser, loaded_dom, screenshot

    print(f"\n4. The HTML report in headless chromium: {page}")
    if find_browser() is None:
        print("   no chromium here: apt-get install chromium")
        return
    dom = loaded_dom(page)
    m = re.search(r'data-images-ok="(\d+)/(\d+)"', dom)
    png = ROOT / "bench_data" / "report_screenshot.png"
    png.parent.mkdir(exist_ok=True)
    img = np.asarray(Image.open(screenshot(page, png)).convert("L"), dtype=float)
    print(f"   images loaded: {m.group(1)}/{m.group(2)}; tables: {dom.count('<table')}; screenshot {png} "
          f"{img.shape[1]}x{img.shape[0]}, grey std {img.std():.1f} ({'not blank' if img.std() > 20 else 'BLANK'})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=300)
    ap.add_argument("--no-demo", action="store_true")
    ap.add_argument("--grid", action="store_true", help="also run the whole --preset bench grid (hours)")
    ap.add_argument("--grid-sequences", type=int, default=None)
    args = ap.parse_args()
    overhead(args.cells)
    page = None
    if not args.no_demo:
        page = demo()
    if args.grid:
        page = grid(args.grid_sequences)
    if page is not None:
        browser(page)
        if not args.grid:
            shutil.rmtree(page.parents[2], ignore_errors=True)


if __name__ == "__main__":
    main()

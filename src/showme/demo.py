"""``showme demo``: the whole pipeline on the built-in synthetic sequence, ending in the HTML report.

1. generates the demo sequence (``showme synth --preset demo``) and a contact sheet;
2. summarises and validates it (``showme info``, ``showme validate``);
3. runs the benchmark runner on it (``showme bench``): stage 1 with ``gt`` (the oracle), ``sfm``,
   ``hand-fixed`` and the best estimator, ``hybrid``, each scored against the GT poses (and the
   detector's keypoints against the GT keypoints); stage 2 with the visual hull baseline ``vh`` from
   every pose source, and the project's best route, ``sdf`` from the ``hybrid`` poses; every mesh
   scored against the GT scan (stage 1 and the ``vh`` cells one a core, each on one thread: they are
   mostly one-threaded; then the best method's cell alone, on every core);
4. writes the report (``showme report``: the paper's tables and figures, an HTML page) and prints its
   path and the headline numbers.
Everything lands in ``OUT``: ``data/``, ``run/`` (the results database, cache and report) and
``demo_results.json``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

BEST_POSES = "hybrid"
BEST_RECON = "sdf"
DEMO_POSES = ("gt", "sfm", "hand-fixed", BEST_POSES)


def _say(msg: str) -> None:
    print(msg, flush=True)


def _fmt(v, unit: str = "", digits: int = 1) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}{unit}"


def run_demo(out: str | Path = "demo_out", frames: int = 90, seed: int = 0, workers: int | None = None) -> dict:
    """Generate the built-in synthetic sequence under ``out`` and run the whole pipeline on it."""
    from dataclasses import replace

    from showme.bench.grid import BenchConfig
    from showme.bench.runner import run_bench
    from showme.bench.store import ResultsStore
    from showme.data.summary import dataset_summary, format_summary
    from showme.data.validate import validate_path
    from showme.report.build import write_report
    from showme.report.tables import table_recon, table_rigid
    from showme.synth.contact_sheet import contact_sheet
    from showme.synth.generate import generate_dataset, preset

    t0 = time.time()
    out = Path(out)
    _say("showme demo: the whole pipeline on the built-in synthetic sequence.\n")
    root = out / "data"
    cfg = replace(preset("demo"), frames=frames, seed=seed)
    _say(f"1. showme synth --preset demo: {cfg.frames} frames at {cfg.width}x{cfg.height} -> {root}")
    (seq_dir,) = generate_dataset(root, cfg)
    sheet = contact_sheet([seq_dir], out / "contact_sheet.png")
    _say(f"   contact sheet (frames with the hand / object / arm masks): {sheet}")

    _say("\n2. showme info / showme validate")
    _say("\n".join("   " + line for line in format_summary(dataset_summary(root)).splitlines()))
    for r in validate_path(root, decode_images=False):
        _say(f"   validate {r.seq_id}: {'ok' if r.ok else r.problems}" + ("; " + "; ".join(r.notes) if r.notes else ""))

    run_dir = out / "run"
    _say(f"\n3. showme bench: stage 1 ({', '.join(DEMO_POSES)}) and stage 2 (vh from every pose source, "
         f"{BEST_RECON} from {BEST_POSES}), each scored -> {run_dir}")
    t_bench = time.time()
    grid = BenchConfig(str(root), poses=list(DEMO_POSES), recon=["vh"], eval_seed=seed)
    # these cells are mostly one-threaded (COLMAP, the hand detector, the scores): one a core, one thread each
    run_bench(grid, run_dir, workers=workers or os.cpu_count() or 1)
    best = BenchConfig(str(root), poses=[BEST_POSES], recon=[BEST_RECON], eval_seed=seed)
    run_bench(best, run_dir, workers=workers or 1)  # one cell, with every core's thread
    t_bench = time.time() - t_bench

    _say("\n4. showme report")
    written = write_report(run_dir, "html,md")
    store = ResultsStore(run_dir)
    cells = store.cells()
    rigid = table_rigid(cells)
    recon = table_recon(cells)
    results: dict = {"sequence": seq_dir.name, "report": str(written["html"]),
                     "poses": {r[0]: dict(zip(rigid.columns[1:], r[1:])) for r in rigid.rows},
                     "recon": {f"{r[0]}+{r[1]}": dict(zip(recon.columns[2:], r[2:])) for r in recon.rows}}
    _say("   Stage 1 (after aligning each trajectory to GT):")
    for m, r in results["poses"].items():
        hand = "" if r["MPJPE (mm)"] is None else (f", detector MPJPE {_fmt(r['MPJPE (mm)'], ' mm')} / PA-MPJPE "
                                                   f"{_fmt(r['PA-MPJPE (mm)'], ' mm')}")
        _say(f"   {m:10s} rot. error {_fmt(r['Rot. err. (°)'], ' deg', 2)}, trans. error "
             f"{_fmt(r['Trans. err. (cm)'], ' cm', 2)}, detection {_fmt(r['Detection (%)'], '%', 0)}{hand}")
    _say("   Stage 2 (F-score against the GT scan; from estimated poses after alignment + ICP):")
    for k, r in results["recon"].items():
        _say(f"   {k:16s} Rec. rate {_fmt(r['Rec. rate (%)'], '%', 0)}, F@5mm {_fmt(r['F@5mm (%)'], '%')}, "
             f"F@2mm {_fmt(r['F@2mm (%)'], '%')}, Acc.† {_fmt(r['Acc.† (cm)'], ' cm', 2)}, "
             f"Comp.† {_fmt(r['Comp.† (cm)'], ' cm', 2)}, {_fmt(r['Time / seq. (s)'], ' s', 0)}")
    best_key = f"{BEST_POSES}+{BEST_RECON}"
    best_row = results["recon"].get(best_key, {})
    results["headline"] = {"route": best_key, "F@5mm (%)": best_row.get("F@5mm (%)"),
                           "F@2mm (%)": best_row.get("F@2mm (%)")}
    _say(f"\n   Headline, the best estimated route ({BEST_POSES} poses, then {BEST_RECON}): F@5mm "
         f"{_fmt(best_row.get('F@5mm (%)'), '%')}, F@2mm {_fmt(best_row.get('F@2mm (%)'), '%')} against the GT scan")
    results["seconds"] = round(time.time() - t0, 1)
    results["seconds_bench"] = round(t_bench, 1)
    (out / "demo_results.json").write_text(json.dumps(results, indent=1, default=float))
    _say(f"\nDone in {results['seconds']} s. Report: {written['html']} (open it in a browser; "
         f"also {written['md']}). Results: {out / 'demo_results.json'}")
    return results

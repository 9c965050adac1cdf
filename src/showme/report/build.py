"""``showme report RUN_DIR``: the tables, figures and HTML page of a benchmark run.

Writes into ``RUN_DIR/report/``: ``figures/`` (PNG: sorted F-scores, F-score against threshold,
per sequence the camera paths and the reconstructions over a few frames) and, by format,
``report.md``, ``tables.tex``, ``csv/<table>.csv``, ``index.html`` (tables, figures and per-sequence
thumbnails, images by relative path, so it opens from disk without a server).
"""

from __future__ import annotations

import html
from pathlib import Path

from showme.bench.store import open_store
from showme.errors import ShowmeError
from showme.log import logger
from showme.outputs import write_text
from showme.report import formats
from showme.report.tables import Table, all_tables, recon_groups

THUMBNAIL_FRAMES = 3


def _figures(cells: list[dict], seqs: dict[str, dict], fig_dir: Path, thumbnails: bool) -> dict:
    """Every figure of the report; returns ``{"summary": [paths], "sequences": {seq_id: {...}}}``."""
    from showme.report.plots import plot_fscore_vs_threshold, plot_sorted_fscores

    fig_dir.mkdir(parents=True, exist_ok=True)
    out = {"summary": [], "sequences": {}}
    if any(c["kind"] == "recon" for c in cells):
        out["summary"].append(plot_sorted_fscores(cells, fig_dir / "fscore_sorted.png"))
        out["summary"].append(plot_fscore_vs_threshold(cells, fig_dir / "fscore_threshold.png"))
    if thumbnails:
        for seq_id, s in seqs.items():
            try:
                out["sequences"][seq_id] = _sequence_figures(seq_id, s, cells, fig_dir / seq_id)
            except ShowmeError as e:  # a sequence folder moved since the run: the tables still come
                logger.warning("report: no figures for %s: %s", seq_id, e.one_line())
    return out


def _sequence_figures(seq_id: str, s: dict, cells: list[dict], d: Path) -> dict:
    import numpy as np

    from showme.data.poses_file import read_poses
    from showme.data.sequence import open_sequence
    from showme.geometry.trajectory import apply_alignment_to_poses
    from showme.report.plots import plot_camera_paths
    from showme.report.thumbnails import overlay_strip

    seq = open_sequence(s["seq_dir"])
    d.mkdir(parents=True, exist_ok=True)
    gt = seq.gt_poses()
    res: dict = {"camera_paths": None, "overlays": []}
    aligned = {}
    for c in cells:
        if c["kind"] != "poses" or c["sequence"] != seq_id or c["status"] != "ok" or c["poses_method"] == "gt":
            continue
        pf_path = Path(c["outputs"].get("poses", ""))
        if not pf_path.is_file():
            continue
        M = np.asarray(c["metrics"]["alignment"]["matrix"])
        aligned[c["poses_method"]] = apply_alignment_to_poses(read_poses(pf_path).poses, M)
    if gt:
        res["camera_paths"] = plot_camera_paths(gt, aligned, d / "camera_paths.png",
                                                f"{seq_id}: GT and estimated camera centres (aligned)")
    for pm, rm, rows in recon_groups(cells):
        c = next((c for c in rows if c["sequence"] == seq_id), None)
        if c is None or c["status"] != "ok" or not Path(c["outputs"].get("mesh", "")).is_file():
            continue
        poses_file = c["outputs"].get("refined_poses") or c["outputs"].get("poses")
        poses = read_poses(poses_file).poses if poses_file and Path(poses_file).is_file() else gt
        p = overlay_strip(seq, c["outputs"]["mesh"], poses, d / f"overlay_{pm}_{rm}.png", THUMBNAIL_FRAMES)
        if p is not None:
            res["overlays"].append((f"{pm} + {rm}", p, c["metrics"].get("fscore_5mm")))
    return res


_CSS = """
body{font-family:system-ui,sans-serif;margin:2em;max-width:1400px;color:#222}
table{border-collapse:collapse;margin:.5em 0}th,td{border:1px solid #bbb;padding:3px 8px;font-size:13px}
th{background:#eef}td{text-align:right}td:first-child,td:nth-child(2){text-align:left}
.note{font-size:12px;color:#555;max-width:1000px}img{max-width:100%;border:1px solid #ddd}
.figs img{max-width:48%;margin-right:1%}.seq{border-top:2px solid #ccc;margin-top:1.5em}
figure{display:inline-block;margin:.3em}figcaption{font-size:12px}
"""


def _html(run_dir: Path, tables: list[Table], figs: dict, info: dict, report_dir: Path) -> str:
    def rel(p: Path) -> str:
        return html.escape(str(Path(p).relative_to(report_dir)))

    cfg = info.get("config") or {}
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>showme report: {html.escape(run_dir.name)}"
             f"</title><style>{_CSS}</style></head><body>",
             f"<h1>showme benchmark report</h1><p>Run folder: <code>{html.escape(str(run_dir))}</code>; data: "
             f"<code>{html.escape(str(cfg.get('data_dir', '?')))}</code>; pose methods: "
             f"{html.escape(', '.join(cfg.get('poses', [])))}; reconstruction methods: "
             f"{html.escape(', '.join(cfg.get('recon', [])))}.</p>"]
    if figs["summary"]:
        parts.append("<h2>Figures</h2><div class='figs'>" + "".join(
            f"<img src='{rel(p)}' alt='{html.escape(p.stem)}'>" for p in figs["summary"]) + "</div>")
    parts.append("<h2>Tables</h2>")
    parts += [formats.to_html(t) for t in tables]
    if figs["sequences"]:
        parts.append("<h2>Sequences</h2>")
    for seq_id, f in figs["sequences"].items():
        parts.append(f"<div class='seq' id='seq-{html.escape(seq_id)}'><h3>{html.escape(seq_id)}</h3>")
        if f["camera_paths"] is not None:
            parts.append(f"<figure><img src='{rel(f['camera_paths'])}' alt='camera paths'>"
                         "<figcaption>camera centres: GT and each estimate after alignment</figcaption></figure>")
        for label, p, f5 in f["overlays"]:
            score = "" if f5 is None else f", F@5mm {f5:.1f}%"
            parts.append(f"<figure><img src='{rel(p)}' alt='{html.escape(label)}'>"
                         f"<figcaption>{html.escape(label)}{score}: the mesh over frames, from its poses"
                         "</figcaption></figure>")
        parts.append("</div>")
    # the page says how many of its images loaded (data-images-ok="loaded/total"), for headless checks
    parts.append("<script>window.addEventListener('load',()=>{const i=[...document.images];document.body.setAttribute("
                 "'data-images-ok',i.filter(x=>x.complete&&x.naturalWidth>0).length+'/'+i.length);});</script>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(run_dir: str | Path, fmts: list[str] | str = "html", out: str | Path | None = None,
                 thumbnails: bool = True) -> dict[str, Path]:
    """Write the report of ``run_dir`` in the formats ``fmts``; returns ``{format: path}``."""
    run_dir = Path(run_dir)
    fmts = [f.strip() for f in fmts.split(",")] if isinstance(fmts, str) else list(fmts)
    bad = [f for f in fmts if f not in formats.FORMATS]
    if bad:
        raise ShowmeError(f"unknown report format(s) {bad}", None, f"use some of {', '.join(formats.FORMATS)}")
    store = open_store(run_dir)
    cells, seqs, info = store.cells(), store.sequences(), store.run_info()
    if not cells:
        raise ShowmeError("the results database has no cells yet", store.path, "run `showme bench` into it first")
    report_dir = Path(out) if out is not None else run_dir / "report"
    report_dir.mkdir(parents=True, exist_ok=True)
    tables = all_tables(cells, seqs)
    written: dict[str, Path] = {}
    figs = {"summary": [], "sequences": {}}
    if "html" in fmts or "md" in fmts:
        figs = _figures(cells, seqs, report_dir / "figures", thumbnails=thumbnails and "html" in fmts)
    if "md" in fmts:
        text = "# showme benchmark report\n\n" + "\n".join(formats.to_markdown(t) for t in tables)
        text += "\n" + "\n".join(f"![{p.stem}]({p.relative_to(report_dir)})" for p in figs["summary"]) + "\n"
        write_text(report_dir / "report.md", text)
        written["md"] = report_dir / "report.md"
    if "latex" in fmts:
        write_text(report_dir / "tables.tex", "% needs \\usepackage{booktabs}\n" +
                   "\n".join(formats.to_latex(t) for t in tables))
        written["latex"] = report_dir / "tables.tex"
    if "csv" in fmts:
        d = report_dir / "csv"
        d.mkdir(exist_ok=True)
        for t in tables:
            write_text(d / f"{t.key}.csv", formats.to_csv(t))
        written["csv"] = d
    if "html" in fmts:
        write_text(report_dir / "index.html", _html(run_dir, tables, figs, info, report_dir))
        written["html"] = report_dir / "index.html"
    return written

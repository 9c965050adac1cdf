"""The paper's tables, computed from the rows of a results store.

Each table is a :class:`Table` (title, column names, rows of cells, notes) that the formats of
:mod:`showme.report.formats` render. Averages follow ``docs/metrics.md``: hand and rigid errors are
means over sequences of per-sequence means (sequences without any estimate leave the error out and
lower the detection rate); a failed reconstruction counts as F = 0 with ratios 0 and is left out of
Acc.† / Comp.†; relative pose quality is the mean ± standard deviation over sequences.
Units at this edge only: cm, mm, degrees, %.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from showme.evaluate.recon import summarize_reconstructions

SIZE_CLASSES = ("small", "large")
TEXTURE_CLASSES = ("textured", "less-textured")
RPQ_KEYS = (("2cm_4deg", "@2cm&4°"), ("5cm_10deg", "@5cm&10°"), ("10cm_20deg", "@10cm&20°"))


@dataclass
class Table:
    """A table: ``key`` (file name), ``title``, ``columns``, ``rows`` (lists of str | float | None), ``notes``."""

    key: str
    title: str
    columns: list[str]
    rows: list[list] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def _scaled(v, k):
    return None if v is None else v * k


def pose_methods(cells: list[dict]) -> list[str]:
    order = ["gt", "sfm", "hand", "hand-median", "hand-fixed", "hand-smooth", "hybrid"]
    names = {c["poses_method"] for c in cells}
    return [m for m in order if m in names] + sorted(names - set(order))


def recon_methods(cells: list[dict]) -> list[str]:
    order = ["vh", "fdr", "sdf"]
    names = {c["recon_method"] for c in cells if c["recon_method"]}
    return [m for m in order if m in names] + sorted(names - set(order))


def _pose_rows(cells: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for c in cells:
        if c["kind"] == "poses":
            out.setdefault(c["poses_method"], []).append(c)
    return out


def table_rigid(cells: list[dict], title: str = "Table 2: hand pose and rigid transforms", key: str = "table2",
                seq_filter=None) -> Table:
    """Hand keypoints (for the methods that detect them) and rigid-transform errors per pose method."""
    t = Table(key, title, ["Poses", "MPJPE (mm)", "PA-MPJPE (mm)", "PCK@30mm (%)", "Hand det. (%)",
                           "Rot. err. (°)", "Trans. err. (cm)", "Detection (%)", "Failed", "Sequences"])
    groups = _pose_rows(cells)
    for m in pose_methods(cells):
        rows = [c for c in groups.get(m, []) if seq_filter is None or seq_filter(c["sequence"])]
        if not rows:
            continue
        ok = [c for c in rows if c["status"] == "ok"]
        hands = [c["metrics"]["hand"] for c in ok if c["metrics"].get("hand")]
        t.rows.append([
            m,
            _mean(h.get("mpjpe_mm") for h in hands), _mean(h.get("pa_mpjpe_mm") for h in hands),
            _mean(h.get("pck_30mm") for h in hands), _mean(h.get("detection_rate") for h in hands),
            _mean(c["metrics"].get("rot_err_deg") for c in ok),
            _scaled(_mean(c["metrics"].get("trans_err_m") for c in ok), 100),
            float(np.mean([c["metrics"].get("detection_rate", 0.0) if c["status"] == "ok" else 0.0 for c in rows])),
            sum(c["status"] != "ok" for c in rows), len(rows)])
    t.notes.append("Errors: mean over sequences of the per-sequence mean over estimated frames, after aligning the "
                   "trajectory to GT (similarity for SfM, rigid for metric methods). Hand columns: the detector's "
                   "keypoints against the GT keypoints (root-aligned / Procrustes), for the hand-based methods.")
    return t


def table_relative_pose(cells: list[dict]) -> Table:
    t = Table("relative_pose", "Relative pose quality (% of frame pairs within both thresholds, mean ± std over "
              "sequences)", ["Poses"] + [label for _, label in RPQ_KEYS])
    groups = _pose_rows(cells)
    for m in pose_methods(cells):
        rows = groups.get(m, [])
        row = [m]
        for k, _ in RPQ_KEYS:
            vals = [(c["metrics"].get("rel_pose_quality") or {}).get(k, 0.0) if c["status"] == "ok" else 0.0
                    for c in rows]
            row.append(f"{np.mean(vals):.1f} ± {np.std(vals):.1f}" if vals else None)
        t.rows.append(row)
    t.notes.append("A pair with a frame without an estimate counts as wrong; a failed sequence scores 0.")
    return t


def recon_groups(cells: list[dict]) -> list[tuple[str, str, list[dict]]]:
    """``(poses, recon, cells)`` for every combination present, in the methods' order."""
    out = []
    for pm in pose_methods(cells):
        for rm in recon_methods(cells):
            rows = [c for c in cells if c["kind"] == "recon" and c["poses_method"] == pm and c["recon_method"] == rm]
            if rows:
                out.append((pm, rm, rows))
    return out


def table_recon(cells: list[dict], title: str = "Table 3: reconstruction", key: str = "table3",
                seq_filter=None) -> Table:
    t = Table(key, title, ["Poses", "Recon", "Rec. rate (%)", "Acc.† (cm)", "Comp.† (cm)", "Acc. ratio@5mm (%)",
                           "Comp. ratio@5mm (%)", "F@5mm (%)", "F@2mm (%)", "Time / seq. (s)", "Sequences"])
    for pm, rm, rows in recon_groups(cells):
        rows = [c for c in rows if seq_filter is None or seq_filter(c["sequence"])]
        if not rows:
            continue
        s = summarize_reconstructions([c["metrics"] for c in rows])
        times = [c["metrics"].get("recon_seconds") for c in rows if c["status"] == "ok"]
        t.rows.append([pm, rm, s["rec_rate"], s["acc_cm_dagger"], s["comp_cm_dagger"], s["acc_ratio_5mm"],
                       s["comp_ratio_5mm"], s["fscore_5mm"], s["fscore_2mm"], _mean(times), s["num_sequences"]])
    t.notes.append("Rec. rate: % of sequences with a non-empty mesh; failed sequences score F = 0 and ratios 0. "
                   "† Acc./Comp.: over reconstructed sequences only, not comparable between rows with different "
                   "Rec. rates. Meshes from GT poses are scored as they are; from estimated poses after the "
                   "trajectory's alignment to GT (refined by ICP unless the run says otherwise).")
    return t


def _split_filter(seqs: dict[str, dict], column: str, value: str):
    return lambda seq_id: (seqs.get(seq_id) or {}).get(column) == value


def breakdown_tables(cells: list[dict], seqs: dict[str, dict]) -> list[Table]:
    """The paper's size and texture breakdowns (its Tables 5-9): Tables 2 and 3 per object class."""
    out = []
    for column, values, label in (("size_class", SIZE_CLASSES, "object size"),
                                  ("texture_class", TEXTURE_CLASSES, "texture")):
        present = [v for v in values if any(s.get(column) == v for s in seqs.values())]
        for v in present:
            f = _split_filter(seqs, column, v)
            slug = v.replace("-", "_")
            out.append(table_rigid(cells, f"Rigid transforms, {label}: {v}", f"rigid_{slug}", f))
            out.append(table_recon(cells, f"Reconstruction, {label}: {v}", f"recon_{slug}", f))
    return out


def table_pose_refinement(cells: list[dict]) -> Table | None:
    """Rotation / translation error of the input poses before and after a method's camera refinement."""
    t = Table("pose_refinement", "Camera refinement by stage 2 (input poses vs refined poses)",
              ["Poses", "Recon", "Rot. err. before (°)", "Rot. err. after (°)", "Trans. err. before (cm)",
               "Trans. err. after (cm)", "Sequences"])
    for pm, rm, rows in recon_groups(cells):
        ref = [c["metrics"]["pose_refinement"] for c in rows if c["status"] == "ok"
               and c["metrics"].get("pose_refinement")]
        if ref:
            t.rows.append([pm, rm, _mean(r["rot_err_deg_before"] for r in ref),
                           _mean(r["rot_err_deg_after"] for r in ref),
                           _scaled(_mean(r["trans_err_m_before"] for r in ref), 100),
                           _scaled(_mean(r["trans_err_m_after"] for r in ref), 100), len(ref)])
    return t if t.rows else None


def table_decompose(cells: list[dict]) -> Table | None:
    """The decompositions of a run with ``--decompose``: the object's F-score against the GT object beside
    the fused mesh taken for the object, the label IoU, the hand's vertex error and MPJPE beside the
    keypoint fit alone, the fingers' contact precision and recall (over all fingers of all sequences)."""
    t = Table("decompose", "Decomposition: the object, the hand and their contacts",
              ["Poses", "Recon", "Object F@5mm (%)", "Fused as object F@5mm (%)", "Label IoU",
               "Hand vertex err. (mm)", "Keypoints alone (mm)", "MPJPE (mm)", "Contact P / R (%)", "Failed",
               "Time / seq. (s)", "Sequences"])
    for pm, rm, rows in recon_groups(cells):
        dec = [c["metrics"].get("decompose") for c in rows if c["status"] == "ok" and c["metrics"].get("decompose")]
        if not dec:
            continue
        ok = [d for d in dec if "error" not in d]
        tp = sum((d.get("contacts") or {}).get("tp", 0) for d in ok)
        fp = sum((d.get("contacts") or {}).get("fp", 0) for d in ok)
        fn = sum((d.get("contacts") or {}).get("fn", 0) for d in ok)
        pr = f"{100 * tp / max(tp + fp, 1):.0f} / {100 * tp / max(tp + fn, 1):.0f}" if ok else None
        t.rows.append([pm, rm, _mean(d["object"]["fscore_5mm"] for d in ok),
                       _mean(d["fused_as_object"]["fscore_5mm"] for d in ok),
                       _mean(d["labels"]["object_iou"] for d in ok), _mean(d["hand"]["mean_vertex_error_mm"] for d in ok),
                       _mean(d["hand"]["keypoints_only_vertex_error_mm"] for d in ok),
                       _mean(d["hand"]["mpjpe_mm"] for d in ok), pr, len(dec) - len(ok),
                       _mean(d.get("seconds") for d in ok), len(dec)])
    t.notes.append("Scored against the GT object and hand after the fused mesh's own alignment; a failed "
                   "decomposition (no hand found) is counted under Failed and left out of the means.")
    return t if t.rows else None


def table_failures(cells: list[dict]) -> Table:
    t = Table("failures", "Failed cells", ["Cell", "Error"])
    for c in cells:
        if c["status"] != "ok":
            t.rows.append([c["cell_id"], c["error"]])
    return t


def table_per_sequence(cells: list[dict], seqs: dict[str, dict]) -> Table:
    combos = [(pm, rm) for pm, rm, _ in recon_groups(cells)]
    t = Table("per_sequence", "F-score@5mm per sequence (%)",
              ["Sequence", "Object", "Size", "Texture"] + [f"{pm}+{rm}" for pm, rm in combos])
    by = {(c["sequence"], c["poses_method"], c["recon_method"]): c for c in cells if c["kind"] == "recon"}
    for seq_id, s in seqs.items():
        row = [seq_id, s.get("object"), s.get("size_class"), s.get("texture_class")]
        for pm, rm in combos:
            c = by.get((seq_id, pm, rm))
            row.append(None if c is None else c["metrics"].get("fscore_5mm", 0.0))
        t.rows.append(row)
    return t


def all_tables(cells: list[dict], seqs: dict[str, dict]) -> list[Table]:
    """Every table of the report, in order."""
    out = [table_rigid(cells), table_recon(cells), table_relative_pose(cells)]
    ref = table_pose_refinement(cells)
    if ref is not None:
        out.append(ref)
    dec = table_decompose(cells)
    if dec is not None:
        out.append(dec)
    out += breakdown_tables(cells, seqs)
    out.append(table_per_sequence(cells, seqs))
    out.append(table_failures(cells))
    return out

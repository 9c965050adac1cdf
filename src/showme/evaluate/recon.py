"""Reconstruction metrics: accuracy, completeness, ratios, F-score, normal consistency.

Protocol (``docs/metrics.md`` §3): units to metres, alignment (``none``,
``poses`` with a given Sim(3), ``icp``), crop of the prediction to the GT's
bounding box grown by 5% about its centre, 200k area-weighted samples per
surface, nearest-neighbour distances both ways.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from showme.data.meshes import Geometry, load_geometry
from showme.errors import ShowmeError
from showme.evaluate.registration import global_registration, icp
from showme.geometry.clouds import surface_tree
from showme.geometry.sampling import sample_triangles, subsample_points
from showme.geometry.transforms import transform_points

ALIGN_MODES = ("none", "poses", "icp")
# Open3D's ICP gathers every target point within its pair distance, so its time grows with the target's
# density: it converges on a subset of the prediction's samples against a subset of the GT's, then
# takes its final steps from a larger subset of the prediction against all GT samples.
ICP_SUBSET = 15_000  # prediction samples ICP converges on
ICP_TARGET_SUBSET = 50_000  # GT samples it converges against
ICP_POLISH_SUBSET = 50_000  # prediction samples of the final steps


@dataclass
class ReconEvalConfig:
    """Settings of one reconstruction evaluation (saved with its results).

    Attributes:
        samples: points sampled on each surface (area weighted).
        seed: sampling seed.
        align: ``none`` | ``poses`` (apply ``transform``) | ``icp`` (refine
            from ``transform``, or from a global registration when none).
        icp_scale: let ICP estimate a scale too.
        crop_margin: growth of the GT bounding box about its centre (0.05 = 5%).
        thresholds_mm: distance thresholds of the ratio / F-score curves.
        pred_units: units of a prediction read from a file: ``auto`` (mm when its bounding box is over
            1), ``m``, ``mm``, or ``none`` (as they are, e.g. the arbitrary units of SfM poses, which
            the transform scales).
    """

    samples: int = 200_000
    seed: int = 0
    align: str = "none"
    icp_scale: bool = False
    crop_margin: float = 0.05
    thresholds_mm: tuple[int, ...] = field(default_factory=lambda: tuple(range(1, 16)))
    pred_units: str = "auto"


def surface_samples(geom: Geometry, count: int, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
    """``count`` area-weighted samples (and normals) on a mesh; a cloud is subsampled to ``count``."""
    if geom.is_mesh:
        return sample_triangles(geom.vertices, geom.faces, count, seed)
    return subsample_points(geom.vertices, geom.normals, count, seed)


def crop_to_box(points: np.ndarray, bounds: np.ndarray, margin: float) -> np.ndarray:
    """Boolean mask of ``points`` (``Nx3``) inside ``bounds`` (``2x3``) grown by ``margin`` about its centre."""
    centre = bounds.mean(0)
    half = (bounds[1] - bounds[0]) / 2 * (1 + margin)
    return np.all(np.abs(points - centre) <= half, axis=1)


def failed_result(reason: str, config: ReconEvalConfig) -> dict:
    """The result of a sequence without a reconstruction: F = 0, ratios 0, no Acc./Comp."""
    zeros = {str(t): 0.0 for t in config.thresholds_mm}
    return {"reconstructed": False, "failure": reason, "acc_cm": None, "comp_cm": None,
            "acc_ratio_5mm": 0.0, "comp_ratio_5mm": 0.0, "fscore_5mm": 0.0, "fscore_2mm": 0.0,
            "fscore_curve": dict(zeros), "acc_ratio_curve": dict(zeros), "comp_ratio_curve": dict(zeros),
            "normal_consistency": None, "config": asdict(config)}


def evaluate_reconstruction(
    pred: Geometry | str | Path | None,
    gt: Geometry | str | Path,
    config: ReconEvalConfig | None = None,
    transform: np.ndarray | None = None,
    crop_bounds: np.ndarray | None = None,
) -> dict:
    """Score a predicted mesh or cloud against the GT scan.

    Args:
        pred: the prediction (a path or a loaded geometry); ``None`` or an
            empty geometry is a failed reconstruction.
        gt: the GT mesh or cloud.
        config: the settings; ``transform``: a ``4x4`` Sim(3) from the
            prediction's frame to the GT frame (mode ``poses``, or ICP start);
            ``crop_bounds``: the ``2x3`` box the prediction is cropped to (default: the GT's own; an
            object scored alone is cropped to the hand-object scan's box, so the hand left in a
            prediction counts against its accuracy).
    Returns:
        a dict with ``acc_cm``, ``comp_cm``, ``acc_ratio_5mm``, ``comp_ratio_5mm``,
        ``fscore_5mm``, ``fscore_2mm`` (percent), ``fscore_curve`` /
        ``acc_ratio_curve`` / ``comp_ratio_curve`` (threshold in mm -> %),
        ``normal_consistency`` (0..1, or None without normals), sample counts,
        the alignment used and the config.
    """
    config = config or ReconEvalConfig()
    if config.align not in ALIGN_MODES:
        raise ShowmeError(f"unknown alignment '{config.align}'", None, f"use one of {', '.join(ALIGN_MODES)}")
    if config.align == "poses" and transform is None:
        raise ShowmeError("alignment 'poses' needs the trajectory alignment (a 4x4 Sim(3))", None,
                          "pass the 'alignment.matrix' of `showme evaluate poses --json` as the transform")
    gt_geom = gt if isinstance(gt, Geometry) else load_geometry(gt)
    if pred is None:
        return failed_result("no prediction", config)
    if not isinstance(pred, Geometry):
        try:
            pred = load_geometry(pred, units=config.pred_units)
        except ShowmeError as e:
            if "empty" in e.problem:
                return failed_result(e.one_line(), config)
            raise
    if len(pred.vertices) == 0:
        return failed_result("empty prediction", config)

    P, Pn = surface_samples(pred, config.samples, config.seed)
    G, Gn = surface_samples(gt_geom, config.samples, config.seed + 1)
    gt_tree = surface_tree(G)

    if config.align == "none":
        M = np.eye(4)
    elif config.align == "poses":
        M = np.asarray(transform, dtype=np.float64)
    else:
        M = (global_registration(P, G, with_scale=config.icp_scale, seed=config.seed) if transform is None
             else np.asarray(transform, dtype=np.float64))
        sub, _ = subsample_points(P, None, ICP_SUBSET, seed=config.seed)
        target, _ = subsample_points(G, None, ICP_TARGET_SUBSET, seed=config.seed + 1)
        M, _ = icp(sub, target, M, with_scale=config.icp_scale)
        polish, _ = subsample_points(P, None, ICP_POLISH_SUBSET, seed=config.seed)
        M, _ = icp(polish, G, M, with_scale=config.icp_scale, dst_tree=gt_tree, iterations=3)
    if not np.allclose(M, np.eye(4)):
        P = transform_points(M, P)
        if Pn is not None:
            Pn = Pn @ M[:3, :3].T
            Pn /= np.maximum(np.linalg.norm(Pn, axis=1, keepdims=True), 1e-12)

    keep = crop_to_box(P, gt_geom.bounds if crop_bounds is None else np.asarray(crop_bounds, float),
                       config.crop_margin)
    num_before_crop = len(P)
    P = P[keep]
    Pn = None if Pn is None else Pn[keep]
    if len(P) == 0:
        out = failed_result("no predicted point inside the GT bounding box", config)
        out["alignment"] = {"mode": config.align, "matrix": M.tolist()}
        return out

    d_acc, j_acc = gt_tree.query(P, workers=-1)
    d_comp, j_comp = surface_tree(P).query(G, workers=-1)

    def ratio(d, t_mm):
        return float(np.mean(d < t_mm * 1e-3) * 100.0)

    acc_curve, comp_curve, f_curve = {}, {}, {}
    for t in config.thresholds_mm:
        a, c = ratio(d_acc, t), ratio(d_comp, t)
        acc_curve[str(t)], comp_curve[str(t)] = a, c
        f_curve[str(t)] = 0.0 if a + c == 0 else 2 * a * c / (a + c)

    def at(t):
        a, c = ratio(d_acc, t), ratio(d_comp, t)
        return a, c, (0.0 if a + c == 0 else 2 * a * c / (a + c))

    a5, c5, f5 = at(5)
    _, _, f2 = at(2)
    nc = None
    if Pn is not None and Gn is not None:
        nc_acc = np.abs(np.sum(Pn * Gn[j_acc], axis=1)).mean()
        nc_comp = np.abs(np.sum(Gn * Pn[j_comp], axis=1)).mean()
        nc = float((nc_acc + nc_comp) / 2)
    return {
        "reconstructed": True,
        "acc_cm": float(d_acc.mean() * 100),
        "comp_cm": float(d_comp.mean() * 100),
        "acc_ratio_5mm": a5,
        "comp_ratio_5mm": c5,
        "fscore_5mm": f5,
        "fscore_2mm": f2,
        "fscore_curve": f_curve,
        "acc_ratio_curve": acc_curve,
        "comp_ratio_curve": comp_curve,
        "normal_consistency": nc,
        "num_pred_samples": int(len(P)),
        "num_pred_cropped": int(num_before_crop - len(P)),
        "num_gt_samples": int(len(G)),
        "units": {"pred": pred.units, "gt": gt_geom.units},
        "alignment": {"mode": config.align, "matrix": M.tolist()},
        "config": asdict(config),
    }


def summarize_reconstructions(results: list[dict | None]) -> dict:
    """Dataset averages in the paper's way.

    Rec. rate = % of sequences reconstructed; F-score and ratios average over
    all sequences with failures scored 0; Acc.† and Comp.† average over the
    reconstructed ones only (not comparable between methods with different
    rates).
    """
    n = len(results)
    ok = [r for r in results if r is not None and r.get("reconstructed")]

    def mean_all(key):
        if n == 0:
            return None
        return float(sum((r or {}).get(key) or 0.0 for r in results) / n)

    def mean_ok(key):
        vals = [r[key] for r in ok if r.get(key) is not None]
        return float(np.mean(vals)) if vals else None

    return {
        "num_sequences": n,
        "rec_rate": (100.0 * len(ok) / n) if n else None,
        "acc_cm_dagger": mean_ok("acc_cm"),
        "comp_cm_dagger": mean_ok("comp_cm"),
        "acc_ratio_5mm": mean_all("acc_ratio_5mm"),
        "comp_ratio_5mm": mean_all("comp_ratio_5mm"),
        "fscore_5mm": mean_all("fscore_5mm"),
        "fscore_2mm": mean_all("fscore_2mm"),
    }

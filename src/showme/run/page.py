"""The HTML page of ``showme run`` (``OUT/index.html``, opens from disk with no server or network).

From the top: a verdict (frames posed and how, the mesh, the quality this route measured on the bench,
and how well the mesh's outline agrees with the masks), the mesh and the camera path in an interactive
3D view (:mod:`showme.run.scene3d`), what each stage did in words, then the figures (frames and
masks, the camera path, turntable renders; ``OUT/figures/``).
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from showme.errors import ShowmeError
from showme.outputs import write_text


def _mask_overlay(rgb: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    out = rgb.astype(np.float32)
    if mask is not None:
        m = mask > 0
        out[m] = 0.5 * out[m] + 0.5 * np.array([255, 60, 60], np.float32)
    return out.clip(0, 255).astype(np.uint8)


# what each route measured on the 12 synthetic `--preset bench` sequences (docs/benchmarks.md: with depth
# 2026-12-15, without depth 2026-12-18 with sfm's loop pairs): the share of frame pairs whose
# relative pose is within 5 cm and 10 degrees
ROUTE_QUALITY = {
    "rgbd-odometry": "with depth this route posed 100% of frame pairs within 5 cm & 10° on the 12 synthetic "
                     "bench sequences",
    "sfm": "without depth this route posed 57.2% of frame pairs within 5 cm & 10° on the 12 synthetic bench "
           "sequences (texture-poor and small objects are the hard ones): check the camera path for jumps",
}


def _method_words(name: str) -> str:
    """The registry's one-line summary of a stage-1 or stage-2 method (or preset) name."""
    from showme.poses.base import REGISTRY as POSES
    from showme.recon.base import REGISTRY as RECON

    for reg in (POSES, RECON):
        try:
            cls, _ = reg.resolve(name)
        except ShowmeError:  # not a name of this registry
            continue
        return f"{name} ({cls.summary})"
    return name


def stage_sentence(name: str, st: dict, poses_info: dict | None = None) -> str:
    """What stage ``name`` of the run did, in words, from its record ``st`` (``run.json``)."""
    status = st.get("status", "")
    if status == "failed":
        return f"Failed: {st.get('error', 'no message')}."
    if status != "done":
        return f"Not run ({status or 'not reached'})."
    if name == "import":
        dropped = st.get("dropped_blurry", 0)
        return (f"{st.get('frames')} frames taken from the {st.get('kind', 'input')}"
                + (f"; {dropped} blurry frame(s) left out" if dropped else "") + ".")
    if name == "masks":
        out = f"Hand-object masks from the {st.get('source', 'sequence')}"
        if st.get("sleeve_rgb"):
            out += " (sleeve colour RGB " + ", ".join(str(int(round(c))) for c in st["sleeve_rgb"]) + ")"
        if st.get("mean_area") is not None:
            out += f"; they cover {100 * st['mean_area']:.1f}% of a frame on average"
        if st.get("empty"):
            out += f", {st['empty']} frame(s) have none"
        if st.get("hand_check") is not None:
            out += f"; the hand detector saw a hand in {st['hand_check']} of 15 frames spread over the video"
        return out + "."
    if name == "intrinsics":
        return (f"Camera: {st.get('source', '')}; fx {st.get('fx', 0):.1f} px, fy {st.get('fy', 0):.1f} px, "
                f"principal point ({st.get('cx', 0):.1f}, {st.get('cy', 0):.1f}).")
    if name == "poses":
        out = f"{st.get('posed')} of {st.get('frames')} frames posed by {_method_words(st.get('method', ''))}"
        info = poses_info or {}
        if info.get("backbone"):
            parts = []
            if info["backbone"] == "rgbd-odometry":
                parts.append("RGB-D odometry as the backbone")
            else:
                parts.append("SfM as the backbone" + (f" ({info['sfm_features']})" if info.get("sfm_features") else ""))
            if info.get("sfm_frames"):
                parts.append(f"{info['sfm_frames']} frames from SfM models")
            if info.get("hand_frames"):
                parts.append(f"{info['hand_frames']} from the hand's motion")
            out += ": " + ", ".join(parts)
        out += "; " + ((st.get("scale") or "metric scale") if st.get("metric_scale") else "scale unknown (units arbitrary)")
        return out + "."
    if name in ("mesh", "preview"):
        return (f"{'Preview' if name == 'preview' else 'Mesh'} by {_method_words(st.get('method', ''))}: "
                f"{st.get('faces', 0):,} faces, in {'metres' if st.get('units') == 'm' else 'arbitrary units'}.")
    if name == "decompose":
        fingers = ", ".join(st.get("fingers_in_contact") or []) or "none"
        return (f"The mesh split into the object ({st.get('object_vertices', 0):,} vertices, closed into a "
                f"{'watertight' if st.get('watertight') else 'not quite closed'} mesh) and the hand "
                f"({st.get('hand_vertices', 0):,} vertices, a parametric hand fitted on them); fingers touching "
                f"the object: {fingers}.")
    if name == "report":
        return "This page."
    return ", ".join(f"{a}: {b}" for a, b in st.items() if a not in ("status", "seconds", "key"))


def verdict(record: dict, poses_info: dict, agreement: dict | None) -> str:
    """The page's opening sentences: frames posed and how, the mesh, the expected quality."""
    st = record["stages"]
    poses, mesh = st.get("poses", {}), st.get("mesh", {})
    out = []
    if poses.get("status") == "done":
        n, total = poses.get("posed", 0), poses.get("frames", 0)
        out.append(f"{'All' if n == total else n} {'' if n == total else 'of '}{total} frames posed"
                   f" by {poses.get('method')}.")
    if mesh.get("status") == "done":
        err, metres = poses.get("scale_rel_std"), mesh.get("units") == "m"
        size = ""
        if err and metres:
            prior = ", from an adult's mean hand: give yours with --hand-length-cm" if poses.get("scale_from_prior") else ""
            size = f" (its size within about +-{100 * err:.0f}%, one standard deviation{prior})"
        out.append(f"Mesh by {mesh.get('method')}: {mesh.get('faces', 0):,} faces, "
                   f"{'in metres' if metres else 'in arbitrary units (no metric scale)'}{size}.")
    else:
        out.append("No mesh: the mesh stage did not finish (see the stages below).")
    quality = ROUTE_QUALITY.get(poses_info.get("backbone", ""))
    if quality:
        out.append("Expected quality: " + quality + ".")
    if agreement and agreement.get("median_iou") is not None:
        iou = agreement["median_iou"]
        word = "good" if iou >= 0.85 else "fair" if iou >= 0.7 else "poor"
        out.append(f"The mesh's outline agrees with the masks {word}ly (median IoU {iou:.2f} over "
                   f"{agreement['frames']} frames, lowest {agreement['min_iou']:.2f}); a low value means the "
                   f"poses or the masks are off." if word != "good" else
                   f"The mesh's outline matches the masks (median IoU {iou:.2f} over {agreement['frames']} frames, "
                   f"lowest {agreement['min_iou']:.2f}).")
    return " ".join(out)


def _parts_overlay(rgb: np.ndarray, parts: list[tuple[object, tuple[int, int, int]]], intr, cam_from_obj: np.ndarray,
                   alpha: float = 0.65) -> tuple[np.ndarray, np.ndarray]:
    """``rgb`` with the meshes of ``parts`` (``(trimesh, colour)``, one frame, the nearest surface wins)
    shaded over it in their colours, and the ``HxW`` pixels they cover."""
    import trimesh

    from showme.geometry.raycast import cast_pixels

    mesh = trimesh.util.concatenate([m for m, _ in parts])
    owner = np.concatenate([np.full(len(m.faces), k) for k, (m, _) in enumerate(parts)])
    colours = np.asarray([c for _, c in parts], np.float32)
    ray, tri, _, _, dirs = cast_pixels(mesh, intr, cam_from_obj)
    out = rgb.astype(np.float32).reshape(-1, 3).copy()
    covered = np.zeros(len(out), bool)
    if len(ray):
        shade = np.clip(np.abs(np.sum(mesh.face_normals[tri] * dirs[ray], axis=1)), 0.15, 1.0)[:, None]
        out[ray] = (1 - alpha) * out[ray] + alpha * shade * colours[owner[tri]]
        covered[ray] = True
    return np.clip(out, 0, 255).astype(np.uint8).reshape(rgb.shape), covered.reshape(rgb.shape[:2])


#: the colours of the object and the hand in the page's figures
OBJECT_RGB, HAND_RGB = (90, 160, 230), (235, 110, 80)


def decompose_figures(out: Path, seq, poses: dict, st: dict, fig: Path) -> list[tuple[str, str]]:
    """The decompose stage's figures: the object and the hand drawn over three frames, and a turntable of
    the two; ``[(file name, caption)]``."""
    import json

    import trimesh
    from PIL import Image

    from showme.data.images import write_png
    from showme.report.thumbnails import crop_square
    from showme.run.colour import turntable

    folder = Path(st["folder"])
    rec = json.loads((folder / "decompose.json").read_text())
    scale = float(rec.get("scale_m_per_unit", 1.0))
    obj = trimesh.load(folder / "object.ply", force="mesh", process=False)
    hand = trimesh.load(folder / "hand.obj", force="mesh", process=False)
    parts = [(obj, OBJECT_RGB), (hand, HAND_RGB)]
    frames = [f for f in seq.frame_ids if poses.get(f) is not None]
    tiles = []
    for f in dict.fromkeys(frames[int(round(i))] for i in np.linspace(0, len(frames) - 1, min(3, len(frames)))):
        rgb = seq.rgb(f)
        h = int(round(rgb.shape[0] * 480 / rgb.shape[1]))
        small = np.asarray(Image.fromarray(rgb).resize((480, h), Image.BILINEAR))
        T = np.asarray(poses[f], float).copy()
        T[:3, 3] *= scale
        img, covered = _parts_overlay(small, parts, seq.intrinsics(f).scaled(480, h), T)
        tiles.append(crop_square(img, covered, 220))
    out_figs = []
    if tiles:
        write_png(fig / "decompose_frames.png", np.concatenate(tiles, axis=1))
        out_figs.append(("decompose_frames.png", "the object (blue) and the fitted hand (red) drawn over frames"))
    both = trimesh.util.concatenate([obj, hand])
    colours = np.concatenate([np.tile(OBJECT_RGB, (len(obj.vertices), 1)), np.tile(HAND_RGB, (len(hand.vertices), 1))])
    write_png(fig / "decompose_turntable.png", turntable(both, colours.astype(np.uint8)))
    out_figs.append(("decompose_turntable.png", "turntable of the object (watertight, blue) and the hand (red)"))
    return out_figs


def write_page(out: Path, seq, poses_path: Path, record: dict) -> Path:
    """Write ``out/index.html``, its figures (``out/figures/``) and its 3D view (``out/viewer/``);
    returns the page's path."""
    import trimesh
    from PIL import Image

    from showme.data.images import write_png
    from showme.data.poses_file import read_poses
    from showme.evaluate.silhouette import silhouette_agreement
    from showme.report.plots import plot_camera_paths
    from showme.run.colour import turntable
    from showme.run.scene3d import view_html, write_viewer

    fig = out / "figures"
    fig.mkdir(exist_ok=True)
    ids = seq.frame_ids
    pick = [ids[int(i)] for i in np.linspace(0, len(ids) - 1, min(6, len(ids)))]
    tiles = []
    for f in pick:
        rgb = seq.rgb(f)
        h, w = rgb.shape[:2]
        s = 240 / w
        small = np.asarray(Image.fromarray(rgb).resize((240, int(h * s))))
        m = seq.mask(f)
        mm = None if m is None else np.asarray(Image.fromarray((m > 0).astype(np.uint8) * 255).resize(
            (240, int(h * s)), Image.NEAREST))
        tiles.append(np.concatenate([small, _mask_overlay(small, mm)], axis=0))
    write_png(fig / "frames_masks.png", np.concatenate(tiles, axis=1))
    pf = read_poses(poses_path)
    posed = {f: T for f, T in pf.poses.items() if T is not None}
    if posed:
        plot_camera_paths({}, {pf.method: pf.poses}, fig / "camera_path.png", "camera centres in the object frame"
                          + ("" if pf.metric_scale else " (scale unknown: units arbitrary)"))
    images = [("frames_masks.png", "frames (top) and the hand-object masks used (bottom, red)")]
    if (fig / "camera_path.png").is_file():
        images.append(("camera_path.png", f"the estimated camera path ({pf.method})"))
    view, agreement = "", None
    for name in ("mesh", "preview"):
        st = record["stages"].get(name, {})
        if st.get("status") == "done":
            mesh = trimesh.load(st["mesh"], process=False)
            colours = None
            if hasattr(mesh.visual, "vertex_colors") and len(mesh.visual.vertex_colors) == len(mesh.vertices):
                colours = np.asarray(mesh.visual.vertex_colors)[:, :3]
            write_png(fig / f"turntable_{name}.png", turntable(mesh, colours))
            images.append((f"turntable_{name}.png", f"turntable of the {name} ({st['method']}, {st['faces']} faces, "
                                                     f"units: {st['units']})"))
            if not view:  # the delivered mesh, else the preview
                units = "metres" if st.get("units") == "m" else "arbitrary units"
                write_viewer(out, mesh, pf.poses, units)
                view = view_html(units)
                agreement = silhouette_agreement(mesh, pf.poses, seq.mask, seq.intrinsics)
    dec = record["stages"].get("decompose", {})
    if dec.get("status") == "done":
        refined = out / "mesh.poses.json"
        images += decompose_figures(out, seq, read_poses(refined).poses if refined.is_file() else pf.poses, dec, fig)
    info = pf.info or {}
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(stage_sentence(k, v, info))}</td>"
                   f"<td>{html.escape(str(v.get('seconds', '')))}</td></tr>" for k, v in record["stages"].items())
    body = "".join(f"<figure><img src='figures/{html.escape(n)}' alt='{html.escape(n)}'><figcaption>"
                   f"{html.escape(c)}</figcaption></figure>" for n, c in images)
    page = out / "index.html"
    write_text(page,
        "<!doctype html><html><head><meta charset='utf-8'><title>showme run</title><style>"
        "body{font-family:system-ui,sans-serif;margin:2em;max-width:1500px}img{max-width:100%;border:1px solid #ddd}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;font-size:13px;text-align:left}"
        "figure{margin:1em 0}.view3d{width:100%;height:520px;border:1px solid #ddd;background:#f2f2f2}"
        ".verdict{font-size:16px;max-width:1100px}.hint{color:#555;font-size:13px}</style></head><body>"
        "<h1>showme run</h1>"
        f"<p class='verdict'>{html.escape(verdict(record, info, agreement))}</p>"
        f"{view}"
        f"<p>Input: <code>{html.escape(str(record['stages'].get('import', {}).get('sequence', '')))}</code>. "
        f"Mesh: <a href='mesh.ply'>mesh.ply</a>, <a href='mesh.glb'>mesh.glb</a>"
        + ("; the object alone: <a href='decompose/object.glb'>decompose/object.glb</a>, the hand: "
           "<a href='decompose/hand.obj'>decompose/hand.obj</a>, contacts: "
           "<a href='decompose/contacts.json'>decompose/contacts.json</a>" if dec.get("status") == "done" else "")
        + "; poses: "
        f"<a href='{html.escape(poses_path.name)}'>{html.escape(poses_path.name)}</a>.</p>"
        "<h2>What each stage did</h2><table><tr><th>stage</th><th>what it did</th><th>seconds</th></tr>"
        f"{rows}</table><h2>Figures</h2>{body}</body></html>")
    return page

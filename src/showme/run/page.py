"""The HTML page of ``showme run``: input frames with their masks, the camera path, turntable renders,
and what each stage did (``OUT/index.html``, images in ``OUT/figures/``, opens from disk)."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from showme.outputs import write_text


def _mask_overlay(rgb: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    out = rgb.astype(np.float32)
    if mask is not None:
        m = mask > 0
        out[m] = 0.5 * out[m] + 0.5 * np.array([255, 60, 60], np.float32)
    return out.clip(0, 255).astype(np.uint8)


def write_page(out: Path, seq, poses_path: Path, record: dict) -> Path:
    """Write ``out/index.html`` and its figures; returns the page's path."""
    import trimesh
    from PIL import Image

    from showme.data.poses_file import read_poses
    from showme.report.plots import plot_camera_paths
    from showme.run.colour import turntable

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
    Image.fromarray(np.concatenate(tiles, axis=1)).save(fig / "frames_masks.png")
    pf = read_poses(poses_path)
    posed = {f: T for f, T in pf.poses.items() if T is not None}
    if posed:
        plot_camera_paths({}, {pf.method: pf.poses}, fig / "camera_path.png", "camera centres in the object frame"
                          + ("" if pf.metric_scale else " (scale unknown: units arbitrary)"))
    images = [("frames_masks.png", "frames (top) and the hand-object masks used (bottom, red)")]
    if (fig / "camera_path.png").is_file():
        images.append(("camera_path.png", f"the estimated camera path ({pf.method})"))
    for name in ("mesh", "preview"):
        st = record["stages"].get(name, {})
        if st.get("status") == "done":
            mesh = trimesh.load(st["mesh"], process=False)
            colours = None
            if hasattr(mesh.visual, "vertex_colors") and len(mesh.visual.vertex_colors) == len(mesh.vertices):
                colours = np.asarray(mesh.visual.vertex_colors)[:, :3]
            Image.fromarray(turntable(mesh, colours)).save(fig / f"turntable_{name}.png")
            images.append((f"turntable_{name}.png", f"turntable of the {name} ({st['method']}, {st['faces']} faces, "
                                                     f"units: {st['units']})"))
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(v.get('status', ''))}</td><td>"
                   f"{html.escape(str(v.get('seconds', '')))}</td><td>"
                   + html.escape(", ".join(f"{a}: {b}" for a, b in v.items() if a not in ("status", "seconds")))
                   + "</td></tr>" for k, v in record["stages"].items())
    body = "".join(f"<figure><img src='figures/{html.escape(n)}' alt='{html.escape(n)}'><figcaption>"
                   f"{html.escape(c)}</figcaption></figure>" for n, c in images)
    page = out / "index.html"
    write_text(page,
        "<!doctype html><html><head><meta charset='utf-8'><title>showme run</title><style>"
        "body{font-family:system-ui,sans-serif;margin:2em;max-width:1500px}img{max-width:100%;border:1px solid #ddd}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:3px 8px;font-size:13px;text-align:left}"
        "figure{margin:1em 0}</style></head><body><h1>showme run</h1>"
        f"<p>Input: <code>{html.escape(str(record['stages'].get('import', {}).get('sequence', '')))}</code>. "
        f"Mesh: <a href='mesh.ply'>mesh.ply</a>, <a href='mesh.glb'>mesh.glb</a>; poses: "
        f"<a href='{html.escape(poses_path.name)}'>{html.escape(poses_path.name)}</a>.</p>"
        "<h2>Stages</h2><table><tr><th>stage</th><th>status</th><th>seconds</th><th>details</th></tr>"
        f"{rows}</table><h2>Figures</h2>{body}</body></html>")
    return page

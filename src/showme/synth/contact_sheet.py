"""A contact sheet: a grid of frames with the label mask overlaid, so a person can see what was generated."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from showme.data.sequence import open_sequence

OVERLAY = {1: (255, 60, 60), 2: (60, 90, 255), 3: (60, 255, 90)}


def overlay_mask(rgb: np.ndarray, labels: np.ndarray, alpha: float = 0.45) -> np.ndarray:
    """``rgb`` with hand (red), object (blue) and arm (green) tinted."""
    out = rgb.astype(np.float32).copy()
    for lab, col in OVERLAY.items():
        m = labels == lab
        out[m] = (1 - alpha) * out[m] + alpha * np.asarray(col, np.float32)
    return out.astype(np.uint8)


def contact_sheet(sequence_dirs: list[Path], out_path: str | Path, frames_per_sequence: int = 6,
                  thumb_width: int = 256) -> Path:
    """One row per sequence: ``frames_per_sequence`` evenly spaced frames, each shown as the RGB frame
    above its mask overlay. Written as PNG."""
    from PIL import Image, ImageDraw

    rows = []
    for d in sequence_dirs:
        seq = open_sequence(d)
        ids = seq.frame_ids
        pick = [ids[int(i)] for i in np.linspace(0, len(ids) - 1, min(frames_per_sequence, len(ids)))]
        tiles = []
        for fid in pick:
            rgb = seq.rgb(fid)
            lab = seq.mask(fid)
            pair = np.concatenate([rgb, overlay_mask(rgb, lab) if lab is not None else rgb], axis=0)
            h = int(round(pair.shape[0] * thumb_width / pair.shape[1]))
            tiles.append(np.asarray(Image.fromarray(pair).resize((thumb_width, h), Image.BILINEAR)))
        row = np.concatenate(tiles, axis=1)
        img = Image.fromarray(row)
        meta = seq.meta
        label = f"{seq.seq_id}  {meta.get('object', '?')} ({meta.get('size_class', '?')}, " \
                f"{meta.get('texture_class', '?')}), {meta.get('grasp_type', '?')} grasp"
        draw = ImageDraw.Draw(img)
        draw.rectangle([0, 0, 8 + 6 * len(label), 14], fill=(0, 0, 0))
        draw.text((4, 2), label, fill=(255, 255, 255))
        rows.append(np.asarray(img))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    from showme.data.images import write_png

    return write_png(Path(out_path), np.concatenate(rows, axis=0))

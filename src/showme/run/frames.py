"""A user's recording into the SHOWMe layout: frames from a video file, an image folder or a sequence.

Videos (mp4 / mov / avi / mkv / webm / m4v) are decoded with OpenCV's bundled FFmpeg (no system
ffmpeg needed). Frames are optionally subsampled (every ``step``-th) and resized (longest side at
most ``max_size``); blurry frames are dropped by a sharpness test (the variance of the Laplacian
below ``blur_ratio`` times the median of the sequence), keeping frame order. The kept frames are
written as ``rgb/NNNNNN.png`` with a ``frames.json`` that records, for each, the index in the input.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from showme.errors import ShowmeError
from showme.outputs import write_json

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass
class ImportConfig:
    """How frames are imported (saved as ``import.json`` in the sequence).

    Attributes:
        step: keep every ``step``-th input frame.
        max_size: longest image side in pixels after resizing (0: keep the size).
        blur_ratio: drop frames whose sharpness is under this fraction of the median (0: keep all).
        max_frames: at most this many frames after subsampling, evenly spread (0: no limit).
    """

    step: int = 1
    max_size: int = 640
    blur_ratio: float = 0.35
    max_frames: int = 0


def input_kind(path: Path) -> str:
    """``video`` | ``images`` | ``sequence`` for a user's INPUT; a one-line error otherwise."""
    from showme.data.sequence import is_sequence_dir

    if not path.exists():
        raise ShowmeError("input not found", path, "give a video file, a folder of images, or a sequence folder")
    if path.is_file():
        if path.suffix.lower() in VIDEO_SUFFIXES:
            return "video"
        raise ShowmeError(f"unsupported input file type '{path.suffix}'", path,
                          f"give a video ({', '.join(VIDEO_SUFFIXES)}) or a folder of images")
    if is_sequence_dir(path):
        return "sequence"
    if any(p.suffix.lower() in IMAGE_SUFFIXES for p in path.iterdir()):
        return "images"
    raise ShowmeError("the folder has no images and is not a sequence", path,
                      f"put the frames there as {', '.join(IMAGE_SUFFIXES)} files")


def read_video(path: Path, step: int = 1):
    """Yield ``(index, rgb HxWx3 uint8)`` of every ``step``-th frame of a video file."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ShowmeError("cannot open the video (unreadable or not a video)", path,
                          "check the file plays, or re-encode it as H.264 mp4")
    index, got = 0, 0
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            if index % step == 0:
                got += 1
                yield index, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            index += 1
    finally:
        cap.release()
    if got == 0:
        raise ShowmeError("the video has no decodable frames", path, "check the file plays, or re-encode it")


def read_images(folder: Path, step: int = 1):
    """Yield ``(index, rgb)`` of every ``step``-th image of a folder, in name order."""
    from PIL import Image

    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    for i, p in enumerate(files):
        if i % step:
            continue
        try:
            yield i, np.asarray(Image.open(p).convert("RGB"))
        except OSError as e:
            raise ShowmeError(f"cannot read the image ({e})", p, "remove or re-save it") from None


def sharpness(rgb: np.ndarray) -> float:
    """The variance of the Laplacian of the grey image (higher is sharper)."""
    import cv2

    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    return float(cv2.Laplacian(grey, cv2.CV_64F).var())


def _resize(rgb: np.ndarray, max_size: int) -> np.ndarray:
    import cv2

    h, w = rgb.shape[:2]
    if max_size <= 0 or max(h, w) <= max_size:
        return rgb
    s = max_size / max(h, w)
    return cv2.resize(rgb, (int(round(w * s)), int(round(h * s))), interpolation=cv2.INTER_AREA)


def import_frames(source: Path, seq_dir: Path, config: ImportConfig) -> dict:
    """Write the frames of a video or image folder into ``seq_dir/rgb``; returns the import record.

    The record (also ``seq_dir/import.json``) has the source, the config, the input size, the kept
    frames with their input indices and sharpness, and the dropped blurry ones.
    """
    from showme.data.layout import frame_id
    from showme.data.writer import SequenceWriter

    kind = input_kind(source)
    frames = read_video(source, config.step) if kind == "video" else read_images(source, config.step)
    kept: list[tuple[int, np.ndarray, float]] = []
    size = None
    for index, rgb in frames:
        size = size or [int(rgb.shape[1]), int(rgb.shape[0])]
        small = _resize(rgb, config.max_size)
        kept.append((index, small, sharpness(small)))
    if config.max_frames and len(kept) > config.max_frames:
        pick = np.unique(np.linspace(0, len(kept) - 1, config.max_frames).round().astype(int))
        kept = [kept[i] for i in pick]
    if len(kept) < 5:
        raise ShowmeError(f"only {len(kept)} frame(s) to work with", source,
                          "record a longer video (a few seconds, the object turning), or lower --frames")
    sharp = np.array([s for _, _, s in kept])
    limit = config.blur_ratio * float(np.median(sharp)) if config.blur_ratio > 0 else -1.0
    writer = SequenceWriter(seq_dir)
    record = {"source": str(source), "kind": kind, "config": asdict(config), "input_size": size,
              "size": [int(kept[0][1].shape[1]), int(kept[0][1].shape[0])], "frames": {}, "dropped_blurry": []}
    n = 0
    for index, rgb, s in kept:
        if s < limit:
            record["dropped_blurry"].append({"input_index": index, "sharpness": s})
            continue
        fid = frame_id(n)
        writer.write_rgb(fid, rgb)
        record["frames"][fid] = {"input_index": index, "sharpness": round(s, 2)}
        n += 1
    write_json(seq_dir / "import.json", record)
    return record

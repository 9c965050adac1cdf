"""``showme synth``: write SHOWMe-like sequences with exact ground truth in the release layout.

Per sequence: ``rgb/``, ``depth/`` (metres, optional RealSense-like noise),
``masks/`` (0 background, 1 hand, 2 object, 3 arm), ``icp_res/*/f_trans.txt``,
``gt_mesh/ho/homesh.obj`` (textured hand+object scan), ``gt_mesh/obj_mesh/objmesh.obj``
(the object in its own frame, placed by ``registration.json``),
``gt_mesh/mano_mesh/mano.obj`` (the anny hand; the release's file name),
``joints/`` (21 keypoints, camera frame), ``intrinsics.json``, ``meta.json``
and ``visibility.json`` (per frame: the visible fraction of the hand).
"""

from __future__ import annotations

import json
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from showme.data.intrinsics import showme_intrinsics
from showme.data.layout import LABEL_HAND, frame_id
from showme.data.writer import SequenceWriter
from showme.errors import ShowmeError
from showme.geometry.camera import Intrinsics, project
from showme.geometry.rotations import rotation_about_axis
from showme.geometry.transforms import make_transform, transform_points
from showme.log import logger, progress
from showme.synth import textures
from showme.synth.grasp import GRASP_TYPES, ObjectSDF, fit_grasp
from showme.synth.objects import load_object
from showme.synth.trajectory import MotionConfig, object_trajectory

VISIBILITY_STEP = 3
#: hand shapes (anny phenotype parameters) of the presets; random sequences draw their own
HAND_SHAPES = (
    {"gender": 0.1, "age": 0.5, "muscle": 0.5, "weight": 0.5, "height": 0.4, "proportions": 0.5},
    {"gender": 0.9, "age": 0.6, "muscle": 0.7, "weight": 0.6, "height": 0.7, "proportions": 0.5},
    {"gender": 0.5, "age": 0.3, "muscle": 0.3, "weight": 0.8, "height": 0.5, "proportions": 0.3},
    {"gender": 0.7, "age": 0.9, "muscle": 0.5, "weight": 0.4, "height": 0.6, "proportions": 0.8},
    {"gender": 0.3, "age": 0.4, "muscle": 0.8, "weight": 0.3, "height": 0.3, "proportions": 0.6},
)


@dataclass
class SequenceSpec:
    """What one sequence shows. ``None`` fields are drawn from the sequence's seed."""

    object: str
    texture_class: str = "textured"  # textured | less-textured
    grasp_type: str = "power"
    hand_shape: dict | None = None
    skin_tone: int | None = None
    sleeve_color: int | None = None


@dataclass
class SynthConfig:
    """Settings of ``showme synth`` (saved in every sequence's meta.json).

    Attributes:
        sequences: how many; frames: per sequence; width/height: image size.
        seed: base seed (sequence i uses seed * 1000 + i).
        objects: object names or mesh paths to draw from (default: the whole library).
        specs: explicit per-sequence specs (presets); otherwise drawn, balanced.
        depth_noise, motion_blur, image_noise_sigma: sensor effects.
        fps: frame rate of the motion; background: "photo", "plain" or "mixed".
        focal_scale: the camera's focal length over the release camera's (scaled to width x height);
            the object is held that much farther away, so it fills the image about as much.
    """

    sequences: int = 1
    frames: int = 300
    width: int = 640
    height: int = 360
    seed: int = 0
    objects: list[str] = field(default_factory=list)
    specs: list[SequenceSpec] = field(default_factory=list)
    depth_noise: bool = True
    motion_blur: bool = True
    image_noise_sigma: float = 2.0
    fps: float = 30.0
    background: str = "mixed"
    png_level: int = 1
    focal_scale: float = 1.0


def preset(name: str) -> SynthConfig:
    """``demo``: 1 sequence of 90 frames at 640x360 (fast, used by ``showme demo``).
    ``bench``: 12 sequences of 300 frames at 640x360: 6 small / 6 large objects, 6 textured /
    6 less-textured, each grasp type 4 times, 5 hand shapes."""
    if name == "demo":
        return SynthConfig(sequences=1, frames=90, specs=[SequenceSpec("006_mustard_bottle", "textured", "power",
                                                                        HAND_SHAPES[0], 1, 0)])
    if name == "bench":
        small = ["010_potted_meat_can", "025_mug", "sphere", "cube", "can", "010_potted_meat_can"]
        large = ["003_cracker_box", "006_mustard_bottle", "021_bleach_cleanser", "004_sugar_box",
                 "035_power_drill", "bottle"]
        specs = []
        for i in range(6):
            for j, obj in enumerate((small[i], large[i])):
                k = 2 * i + j
                specs.append(SequenceSpec(obj, "textured" if (i + j) % 2 == 0 else "less-textured",
                                          GRASP_TYPES[k % 3], HAND_SHAPES[k % len(HAND_SHAPES)], k % 6, k % 4))
        return SynthConfig(sequences=12, frames=300, specs=specs)
    raise ShowmeError(f"unknown preset '{name}'", None, "use --preset demo or --preset bench")


def _draw_spec(cfg: SynthConfig, i: int, rng: np.random.Generator) -> SequenceSpec:
    from showme.synth.objects import library_names

    pool = cfg.objects or library_names()
    return SequenceSpec(pool[i % len(pool)] if cfg.objects else pool[int(rng.integers(len(pool)))],
                        ("textured", "less-textured")[i % 2], GRASP_TYPES[i % 3],
                        {k: float(rng.uniform(0.1, 0.9)) for k in HAND_SHAPES[0]})


def sequence_id(seed: int, index: int) -> str:
    """A 14-digit id in the release's style (a capture timestamp), unique per (seed, index)."""
    return f"{20230101000000 + (seed % 100000) * 1000 + index:014d}"


def generate_dataset(out_dir: str | Path, cfg: SynthConfig, overwrite: bool = False) -> list[Path]:
    """Write ``cfg.sequences`` sequences into ``out_dir``; a sequence already complete with the same
    settings is kept (its ``meta.json`` records them)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not cfg.focal_scale > 0:
        raise ShowmeError(f"focal_scale {cfg.focal_scale} is not positive", None, "give a focal_scale such as 1.0 or 1.3")
    paths = []
    for i in range(cfg.sequences):
        seed = cfg.seed * 1000 + i
        rng = np.random.default_rng(seed)
        spec = cfg.specs[i] if i < len(cfg.specs) else _draw_spec(cfg, i, rng)
        sid = sequence_id(cfg.seed, i)
        path = out_dir / sid
        settings = _settings(cfg, spec, seed)
        meta_p = path / "meta.json"
        if meta_p.is_file() and not overwrite:
            try:
                if json.loads(meta_p.read_text()).get("generator_settings") == settings:
                    logger.info("%s: already generated with these settings, kept", sid)
                    paths.append(path)
                    continue
            except json.JSONDecodeError:
                pass
        paths.append(generate_sequence(path, cfg, spec, seed))
    return paths


def _settings(cfg: SynthConfig, spec: SequenceSpec, seed: int) -> dict:
    d = asdict(replace(cfg, specs=[]))
    if d["focal_scale"] == 1.0:  # the release camera: settings (and so datasets) as before the option
        del d["focal_scale"]
    d["spec"] = asdict(spec)
    d["sequence_seed"] = seed
    return json.loads(json.dumps(d))


def generate_sequence(path: str | Path, cfg: SynthConfig, spec: SequenceSpec, seed: int) -> Path:
    """Render and write one sequence (see the module docstring)."""
    from showme.synth.hand import AnnyHand
    from showme.synth.render import (NoiseBank, SceneRenderer, background_depth, composite, motion_blur,
                                     random_lighting, realsense_depth_noise, sensor_noise)
    from showme.synth.scene import coloured_hand, forearm, scan_mesh, textured_object

    t0 = time.time()
    path = Path(path)
    rng = np.random.default_rng(seed)
    obj = load_object(spec.object)
    if spec.texture_class == "textured":
        albedo, tex_name = textures.textured_albedo(rng)
    else:
        albedo, tex_name = textures.uniform_albedo(rng)
    shape = spec.hand_shape or {k: float(rng.uniform(0.1, 0.9)) for k in HAND_SHAPES[0]}
    skin = textures.SKIN_TONES[spec.skin_tone if spec.skin_tone is not None else int(rng.integers(6))]
    sleeve = textures.SLEEVE_COLORS[spec.sleeve_color if spec.sleeve_color is not None else int(rng.integers(4))]

    logger.info("%s: fitting a %s grasp to %s", path.name, spec.grasp_type, obj.name)
    hand = AnnyHand()
    sdf = ObjectSDF(obj.mesh, seed=seed)
    grasp = fit_grasp(hand, obj.mesh, spec.grasp_type, rng, shape, sdf)
    hand_frame_vertices = hand.forward(grasp.pose)["vertices"]
    arm, arm_dir = forearm(hand_frame_vertices, grasp.obj_from_hand, sleeve)
    arm_pen = float(max(0.0, -sdf(np.asarray(arm.vertices)).min()) * 1e3)

    obj_tex = textured_object(obj.mesh, albedo)
    hand_mesh = coloured_hand(grasp.vertices, hand.faces, skin, rng)
    intr = showme_intrinsics(cfg.width, cfg.height)
    if cfg.focal_scale != 1.0:
        intr = Intrinsics(intr.fx * cfg.focal_scale, intr.fy * cfg.focal_scale, intr.cx, intr.cy, intr.width, intr.height)
    ho_vertices = np.vstack([obj.mesh.vertices, grasp.vertices])
    centre = 0.5 * (ho_vertices.min(0) + ho_vertices.max(0))
    motion = MotionConfig(fps=cfg.fps, distance_m=float(rng.uniform(0.42, 0.55)) * cfg.focal_scale)
    poses = object_trajectory(cfg.frames, arm_dir, motion, rng, centre_obj=centre)

    if cfg.background == "plain" or (cfg.background == "mixed" and rng.random() < 1 / 3):
        bg = np.broadcast_to(rng.uniform(60, 200, 3), (cfg.height, cfg.width, 3)).astype(np.uint8).copy()
        bg_name = "plain"
    else:
        bg, bg_name = textures.background_image(rng, cfg.width, cfg.height)
        while bg_name == "plain":
            bg, bg_name = textures.background_image(rng, cfg.width, cfg.height)
    bg_depth = background_depth(intr, float(rng.uniform(1.2, 1.8)), rng.uniform(-0.15, 0.15, 2))
    lighting = random_lighting(rng)

    writer = SequenceWriter(path, mesh_units="m", png_level=cfg.png_level)
    writer.write_intrinsics(shared=intr)
    obj_pose = make_transform(rotation_about_axis(rng.normal(size=3), rng.uniform(0, np.pi)), rng.uniform(-0.05, 0.05, 3))
    obj_local = obj_tex.copy()
    obj_local.apply_transform(np.linalg.inv(obj_pose))
    writer.write_mesh("ho", scan_mesh(obj.mesh, albedo, grasp.vertices, hand.faces, skin))
    writer.write_mesh("obj", obj_local)
    writer.write_mesh("hand", hand_mesh)
    writer.write_registration(obj_pose)

    # image position of the hand-object centre in every frame (the motion-blur direction and length)
    centre_uv, _ = project(intr.K, np.einsum("fij,j->fi", poses[:, :3, :3], centre) + poses[:, :3, 3])
    renderer = SceneRenderer(intr, obj_tex, hand_mesh, arm, lighting)
    noise = NoiseBank(rng, cfg.height, cfg.width)
    visibility = {}
    unoccluded = {}
    pool = ThreadPoolExecutor(max_workers=2)
    pending = []
    t_loop = time.time()
    try:
        for k in progress(range(cfg.frames), f"rendering {path.name}", total=cfg.frames):
            fid = frame_id(k)
            T = poses[k]
            # the hand alone is rendered every VISIBILITY_STEP frames (and the last); in between its
            # unoccluded pixel count is interpolated (it changes smoothly with the motion)
            alone = k % VISIBILITY_STEP == 0 or k == cfg.frames - 1
            frame = renderer.render(T, hand_alone=alone)
            if alone:
                unoccluded[k] = frame["hand_pixels_unoccluded"]
            rgba = frame["rgba"]
            if cfg.motion_blur and k > 0:
                rgba = motion_blur(rgba, 0.5 * (centre_uv[k] - centre_uv[k - 1]))
            rgb = sensor_noise(composite(rgba, bg), noise, cfg.image_noise_sigma)
            depth = np.where(frame["labels"] > 0, frame["depth"], bg_depth)
            if cfg.depth_noise:
                depth = realsense_depth_noise(depth, noise)
            labels = frame["labels"]
            visibility[fid] = {"hand_pixels": int(np.count_nonzero(labels == LABEL_HAND)),
                               "object_pixels": int(np.count_nonzero(labels == 2))}
            joints = transform_points(T, grasp.keypoints)
            pending += [pool.submit(writer.write_rgb, fid, rgb), pool.submit(writer.write_mask, fid, labels),
                        pool.submit(writer.write_depth, fid, depth)]
            writer.write_pose(fid, T)
            writer.write_joints(fid, joints)
            if len(pending) > 24:
                for p in pending:
                    p.result()
                pending = []
        for p in pending:
            p.result()
    finally:
        pool.shutdown(wait=True)
        renderer.close()
    loop_s = time.time() - t_loop
    ks = np.array(sorted(unoccluded))
    full = np.interp(np.arange(cfg.frames), ks, [unoccluded[k] for k in ks])
    for k, fid in enumerate(sorted(visibility)):
        v = visibility[fid]
        v["hand_pixels_unoccluded"] = int(round(full[k]))
        v["hand_visible"] = round(min(1.0, v["hand_pixels"] / max(full[k], 1.0)), 4)
    (path / "visibility.json").write_text(json.dumps(visibility, indent=0, sort_keys=True))
    writer.write_meta({
        "object": obj.name, "object_source": obj.source, "size_class": obj.size_class,
        "object_extent_m": round(obj.extent, 4), "texture_class": spec.texture_class, "texture": tex_name,
        "grasp_type": spec.grasp_type, "grasp": grasp.summary(), "arm_penetration_mm": round(arm_pen, 3),
        "hand_model": "anny (anny-hand.R / hand.R; gt_mesh/mano_mesh/mano.obj holds it)",
        "hand_shape": shape, "skin_tone_rgb": list(skin), "sleeve_color_rgb": list(sleeve),
        "background": bg_name, "lighting": {"direction": lighting.direction.round(4).tolist(),
                                            "intensity": lighting.intensity, "ambient": lighting.ambient},
        "fps": cfg.fps, "frames": cfg.frames, "seed": seed, "generator": "showme.synth",
        "timing_s": {"setup": round(t_loop - t0, 2), "frames": round(loop_s, 2),
                     "frames_per_s": round(cfg.frames / max(loop_s, 1e-9), 2)},
        "generator_settings": _settings(cfg, spec, seed),
    })
    logger.info("%s: %d frames in %.1f s (setup %.1f s, then %.1f frames/s), grasp %s, fingers in contact %s, "
                "penetration %.2f mm", path.name, cfg.frames, time.time() - t0, t_loop - t0,
                cfg.frames / max(loop_s, 1e-9), spec.grasp_type,
                ",".join(grasp.contacts) or "none", grasp.penetration_mm)
    return path


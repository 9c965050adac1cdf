"""``showme run INPUT --out OUT_DIR``: a user's own recording in, a mesh and a report out.

Stages, each writing files into ``OUT_DIR`` and reused on a rerun when its inputs and settings are
unchanged (so an interrupted run picks up where it stopped):

1. ``import``: the frames into the SHOWMe layout (``OUT/sequence/``, :mod:`showme.run.frames`); a
   sequence folder in the layout is used in place.
2. ``masks``: the sequence's own when it has them, else the static-background model minus the
   sleeve colour (:mod:`showme.masks`), written as ``masks/`` (hand and object as one label).
   A short check that a hand is seen at all comes first.
3. ``intrinsics``: the ones given (``--fx --fy --cx --cy`` or ``--intrinsics FILE``), else a default
   from the image size (a 70° horizontal field of view, the principal point at the centre), refined
   by SfM with the focal length free when SfM registers at least half of the frames and its bundle
   adjustment constrains the focal length better than the default (:mod:`showme.run.focal`). Written as
   ``intrinsics.json``; ``run.json`` says which was used and why.
4. ``poses``: stage 1 (default ``hybrid``), ``OUT/poses.json``. A method with a ``video`` preset runs
   with it unless another preset is named (``hybrid`` is ``hybrid-video``: ``showme methods`` lists it).
5. ``preview``: the visual hull (``OUT/preview_vh.ply``), written before the slower method.
6. ``mesh``: stage 2 (default ``sdf``, so ``sdf-video``), ``OUT/mesh.ply`` and ``OUT/mesh.glb`` with vertex colours
   from the frames; in metres when the poses are metric (the hand gives the scale).
7. ``decompose``: the mesh split into the object (``OUT/decompose/object.ply``, watertight), the
   parametric hand fitted on it and their contacts (:mod:`showme.decompose`); a failure here (no hand
   found) is recorded and the run goes on: the mesh stays as it is.
8. ``report``: ``OUT/index.html`` with frames, masks, the camera path and turntable renders.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from showme.errors import ShowmeError
from showme.reuse import settings_digest

DEFAULT_HFOV_DEG = 70.0

#: the preset a method runs with in ``showme run`` when it has one and the user named none
#: (``sfm-video``, ``hybrid-video``, ``sdf-video``: :data:`showme.poses.sfm.VIDEO_SFM`, ``sdf``'s presets)
VIDEO_PRESET = "video"

EXIT_NO_HAND = 3
EXIT_STATIC = 4


@dataclass
class RunConfig:
    """Everything ``showme run`` does (saved in ``OUT/run.json``)."""

    poses: str = "hybrid"
    recon: str = "sdf"
    preview: bool = True
    intrinsics: list[float | None] | None = None  # fx, fy, cx, cy in pixels of the input (cx, cy None: centre)
    sleeve_rgb: list[float] | None = None
    sleeve_shades: bool = False  # the background model's masks drop the sleeve's shades too (MaskSettings)
    step: int = 1
    max_size: int = 640
    max_frames: int = 300  # a longer video is subsampled evenly to this many frames (0: keep all)
    hand_length_m: float | None = None  # the person's hand length (metres): the poses' metric scale (None: a prior)
    blur_ratio: float = 0.35
    recon_conf: dict = field(default_factory=dict)
    poses_conf: dict = field(default_factory=dict)
    decompose: bool = True
    decompose_conf: dict = field(default_factory=dict)


def _say(msg: str) -> None:
    print(msg, flush=True)


def stage_key(previous: str, **settings) -> str:
    """The key of a stage: a hash of the previous stage's key and this stage's own settings, so a change
    anywhere upstream redoes every stage after it."""
    return settings_digest([previous, settings], 16)


def method_settings(kind: str, method: str, conf: dict) -> dict:
    """Every setting ``method`` (a ``kind`` "poses" or "recon" method or preset name) runs with under the
    overrides ``conf``: what a stage's key holds, so that a new version's other defaults (a preset of
    fewer iterations, say) make a rerun compute the stage again instead of reusing the old result."""
    if kind == "poses":
        from showme.poses.base import get_method
    else:
        from showme.recon.base import get_method
    return get_method(method, conf).conf.to_dict()


#: the stages in their order: a stage that is computed again makes every later one stale
STAGES = ("import", "masks", "intrinsics", "poses", "preview", "mesh", "decompose", "report")


class RunRecord:
    """``OUT/run.json``: the config, and per stage its status, key, seconds and what it found.

    A stage about to be computed again is first removed with every later stage (:meth:`start`), so that a
    run stopped in the middle (Ctrl-C, a kill) never leaves a later stage marked done over inputs that
    were rewritten since; its files are then computed again on the next run."""

    def __init__(self, out: Path, config: RunConfig):
        self.path = out / "run.json"
        old = json.loads(self.path.read_text()) if self.path.is_file() else {}
        self.data = {"config": asdict(config), "stages": old.get("stages", {})}

    def stage(self, name: str) -> dict:
        return self.data["stages"].get(name, {})

    def current(self, name: str, key: str) -> bool:
        """Whether stage ``name`` finished earlier with inputs and settings of key ``key``."""
        st = self.stage(name)
        return st.get("status") == "done" and st.get("key") == key

    def start(self, name: str) -> None:
        """Stage ``name`` is computed now: it and every later stage stop counting as done."""
        later = STAGES[STAGES.index(name):]
        if any(k in self.data["stages"] for k in later):
            self.data["stages"] = {k: v for k, v in self.data["stages"].items() if k not in later}
            self.save()

    def done(self, name: str, **info) -> None:
        self.data["stages"][name] = {"status": "done", **info}
        self.save()

    def failed(self, name: str, error: str) -> None:
        self.data["stages"][name] = {"status": "failed", "error": error}
        self.save()

    def save(self) -> None:
        from showme.outputs import write_json

        write_json(self.path, self.data, default=str)


def default_intrinsics(width: int, height: int, hfov_deg: float = DEFAULT_HFOV_DEG):
    """A pinhole camera for ``width x height`` images with a ``hfov_deg`` horizontal field of view."""
    from showme.geometry.camera import Intrinsics

    f = width / (2 * np.tan(np.deg2rad(hfov_deg) / 2))
    return Intrinsics(f, f, width / 2, height / 2, width, height)


def run_pipeline(input_path: str | Path, out: str | Path, config: RunConfig | None = None) -> dict:
    """Run every stage of ``showme run`` on ``input_path`` into ``out``; returns the run record.

    A stage is reused when it finished before with the same key (its settings and its inputs' keys);
    an error keeps every file already written and is recorded in ``run.json`` under its stage.
    """
    from showme.poses.base import REGISTRY as POSES
    from showme.recon.base import REGISTRY as RECON

    config = config or RunConfig()
    poses_method, recon_method = video_method(config.poses, POSES), video_method(config.recon, RECON)
    check_hand_length(config.hand_length_m, poses_method)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rec = RunRecord(out, config)
    stage = "import"
    try:
        seq, key = _import(Path(input_path), out, config, rec)
        stage = "masks"
        seq, key = _masks(seq, config, rec, key)
        stage = "intrinsics"
        seq, key = _intrinsics(seq, out, config, rec, key)
        stage = "poses"
        poses_path, key = _poses(seq, out, config, rec, key, poses_method)
        if config.preview and RECON.resolve(recon_method)[0].name != "vh":
            stage = "preview"
            _mesh(seq, poses_path, "vh", out / "preview_vh.ply", {}, rec, "preview", key)
        stage = "mesh"
        mesh_key = _mesh(seq, poses_path, recon_method, out / "mesh.ply", config.recon_conf, rec, "mesh", key)
        if config.decompose:
            stage = "decompose"
            _decompose(seq, poses_path, out, config, rec, mesh_key)
        stage = "report"
        from showme.run.page import write_page

        rec.start("report")
        page = write_page(out, seq, poses_path, rec.data)
        rec.done("report", page=str(page))
    except ShowmeError as e:
        rec.failed(stage, e.one_line())
        raise
    except KeyboardInterrupt:
        rec.failed(stage, "interrupted")
        _say(f"showme run: interrupted during '{stage}'; rerun the same command to continue from there")
        raise
    _say(f"\nshowme run: done. Mesh: {out / 'mesh.ply'} and {out / 'mesh.glb'}; report: {out / 'index.html'}")
    return rec.data


def _import(source: Path, out: Path, config: RunConfig, rec: RunRecord):
    from showme.data.sequence import open_sequence
    from showme.run.frames import ImportConfig, import_frames, input_kind

    t0 = time.time()
    kind = input_kind(source)
    if kind == "sequence":
        seq = open_sequence(source)
        key = stage_key("", source=str(source.resolve()))
        rec.done("import", key=key, kind=kind, sequence=str(seq.path), frames=len(seq.frame_ids), seconds=0.0)
        return seq, key
    seq_dir = out / "sequence"
    icfg = ImportConfig(config.step, config.max_size, config.blur_ratio, config.max_frames)
    key = stage_key("", source=str(source.resolve()), size=source.stat().st_size, config=asdict(icfg))
    if rec.current("import", key) and (seq_dir / "import.json").is_file():
        _say(f"1. import: reusing {seq_dir} ({rec.stage('import')['frames']} frames)")
        return open_sequence(seq_dir), key
    rec.start("import")
    if seq_dir.exists():
        import shutil

        shutil.rmtree(seq_dir)
    _say(f"1. import: frames of {source} ({kind}) -> {seq_dir}")
    r = import_frames(source, seq_dir, icfg)
    _say(f"   {len(r['frames'])} frames at {r['size'][0]}x{r['size'][1]} (input {r['input_size'][0]}x"
         f"{r['input_size'][1]}, every {config.step}), {len(r['dropped_blurry'])} blurry frame(s) dropped")
    rec.done("import", key=key, kind=kind, sequence=str(seq_dir), frames=len(r["frames"]),
             dropped_blurry=len(r["dropped_blurry"]), seconds=round(time.time() - t0, 2))
    return open_sequence(seq_dir), key


def _hand_check(seq, samples: int = 15) -> int:
    """How many of ``samples`` evenly spaced frames show a hand to the detector; an error when none."""
    from showme.poses.detector import HandDetector

    ids = seq.frame_ids
    pick = [ids[int(i)] for i in np.linspace(0, len(ids) - 1, min(samples, len(ids)))]
    with HandDetector(video=False) as det:
        found = sum(det.detect(seq.rgb(f)) is not None for f in pick)
    if found == 0:
        raise ShowmeError(f"no hand found in any of {len(pick)} frames spread over the video", seq.path / "rgb",
                          "film the hand holding the object in view (the hand gives the poses and the scale)",
                          exit_code=EXIT_NO_HAND)
    return found


def _masks(seq, config: RunConfig, rec: RunRecord, key: str):
    from showme.data.layout import LABEL_OBJECT
    from showme.data.sequence import open_sequence
    from showme.data.writer import SequenceWriter
    from showme.masks import MaskSource, sleeve_shades_key

    own = rec.stage("import").get("kind") == "sequence" and seq.has_masks
    key = stage_key(key, sleeve_rgb=config.sleeve_rgb, own=own, **sleeve_shades_key(config.sleeve_shades))
    if rec.current("masks", key):
        _say(f"2. masks: reusing ({rec.stage('masks')['source']})")
        return seq, key
    t0 = time.time()
    rec.start("masks")
    if own:
        found = _hand_check(seq)
        _say("2. masks: the sequence's own")
        rec.done("masks", key=key, source="the sequence's own masks", hand_check=found,
                 seconds=round(time.time() - t0, 2))
        return seq, key
    words = "static-background model minus the sleeve colour" + (" and its shades" if config.sleeve_shades else "")
    _say(f"2. masks: {words}")
    try:
        src = MaskSource(seq, "background", config.sleeve_rgb, config.sleeve_shades)
    except ShowmeError as e:
        if "hardly change" in e.problem:
            raise ShowmeError(e.problem, e.path, e.fix, exit_code=EXIT_STATIC) from None
        raise
    found = _hand_check(seq)
    w = SequenceWriter(seq.path)
    areas = []
    for fid in seq.frame_ids:
        m = src(fid)
        areas.append(float(m.mean()))
        w.write_mask(fid, (m * LABEL_OBJECT).astype(np.uint8))
    rec.done("masks", key=key, source=words, sleeve_rgb=src.sleeve_rgb,
             hand_check=found, mean_area=round(float(np.mean(areas)), 4), empty=int(sum(a == 0 for a in areas)),
             seconds=round(time.time() - t0, 2))
    return open_sequence(seq.path), key


def _intrinsics(seq, out: Path, config: RunConfig, rec: RunRecord, key: str):
    """Write the intrinsics (given, or estimated) into the sequence; returns the sequence reopened."""
    from showme.data.intrinsics import write_intrinsics
    from showme.data.sequence import open_sequence
    from showme.geometry.camera import Intrinsics
    from showme.poses.run import estimate_poses
    from showme.run.focal import choose_focal

    own = rec.stage("import").get("kind") == "sequence" and (seq.path / "intrinsics.json").is_file()
    # the static-pixel filter the user set for the poses' SfM is the focal-length run's too (in the key only
    # when set: the runs made before it keep their intrinsics)
    static = _user_static_filter(config.poses_conf)
    user_sfm = {} if static is None else {"static_filter": static}
    key = stage_key(key, intrinsics=config.intrinsics, own=own, **user_sfm)
    if rec.current("intrinsics", key) and (seq.path / "intrinsics.json").is_file():
        _say(f"3. intrinsics: reusing ({rec.stage('intrinsics')['source']})")
        return seq, key
    t0 = time.time()
    rec.start("intrinsics")
    sfm_file = None
    w, h = seq.intrinsics().width, seq.intrinsics().height
    if config.intrinsics is not None:  # in pixels of the input: scaled by the import's resize
        fx, fy, cx, cy = config.intrinsics
        imp = json.loads((seq.path / "import.json").read_text()) if (seq.path / "import.json").is_file() else {}
        s = imp["size"][0] / imp["input_size"][0] if imp.get("input_size") else 1.0
        cx = (cx * s) if cx is not None else w / 2
        cy = (cy * s) if cy is not None else h / 2
        intr, source = Intrinsics(fx * s, fy * s, cx, cy, w, h), "given" + (f" (scaled by {s:.3f} with the frames)"
                                                                           if s != 1.0 else "")
    elif own:
        intr, source = seq.intrinsics(), "the sequence's intrinsics.json"
    else:
        intr = default_intrinsics(w, h)
        write_intrinsics(seq.path / "intrinsics.json", intr)
        seq = open_sequence(seq.path)
        _say(f"3. intrinsics: none given; default from the image size (fx = fy = {intr.fx:.1f} px, a "
             f"{DEFAULT_HFOV_DEG:.0f} deg field of view), refined by SfM with the focal length free")
        source = "default from the image size"
        pf, sfm_path = estimate_poses(seq, f"sfm-{VIDEO_PRESET}", out / "work" / "poses_sfm_focal.json",
                               _sfm_settings("sfm", {"refine_focal": True, "sleeve_rgb": config.sleeve_rgb, **user_sfm},
                                             _estimated_masks(rec)), force=True)
        registered = sum(T is not None for T in pf.poses.values())
        cams = (pf.info.get("cameras") or [[]])[0]
        verdict = f"SfM registered {registered}/{len(pf.poses)} frames: not enough to refine it"
        if registered >= 0.5 * len(pf.poses) and cams:
            fx, fy = cams[0][:2]
            stds = (pf.info.get("focal_std") or [None])[0]
            choice = choose_focal(intr.fx, fx, fy, stds[0] if stds else None)
            verdict = choice.verdict
            if choice.from_sfm:
                intr = Intrinsics(choice.fx, choice.fy, intr.cx, intr.cy, w, h)
                source = f"refined by SfM ({registered}/{len(pf.poses)} frames registered; {verdict})"
                # its model is consistent with the focal length kept: the poses stage's sfm reuses it
                sfm_file = str(sfm_path)
        if source.startswith("default"):
            source += f" ({verdict})"
    if not own:
        write_intrinsics(seq.path / "intrinsics.json", intr)
    _say(f"   intrinsics {source}: fx {intr.fx:.1f}, fy {intr.fy:.1f}, cx {intr.cx:.1f}, cy {intr.cy:.1f}")
    rec.done("intrinsics", key=key, source=source, fx=intr.fx, fy=intr.fy, cx=intr.cx, cy=intr.cy,
             sfm_file=sfm_file, seconds=round(time.time() - t0, 2))
    return open_sequence(seq.path), key


def _estimated_masks(rec: RunRecord) -> bool:
    """Whether the masks stage wrote the static-background model's masks (not the sequence's own)."""
    return str(rec.stage("masks").get("source", "")).startswith("static-background")


def video_method(name: str, registry) -> str:
    """``name`` with its method's ``video`` preset (:data:`VIDEO_PRESET`) when it has one and ``name`` names
    no preset: the settings measured on imported videos, listed by ``showme methods``."""
    cls, preset = registry.resolve(name)
    if preset is None and VIDEO_PRESET in cls.presets:
        return f"{cls.name}-{VIDEO_PRESET}"
    return name


def _user_static_filter(conf: dict):
    """The static-pixel filter the user set in the poses settings ``conf`` (``static_filter`` of ``sfm``,
    ``sfm.static_filter`` or ``sfm: {static_filter: ...}`` of a hybrid), else ``None``."""
    spellings = (conf.get("static_filter"), conf.get("sfm.static_filter"), (conf.get("sfm") or {}).get("static_filter"))
    for value in spellings:
        if value is not None:
            return value
    return None


def _sfm_settings(method: str, conf: dict, estimated_masks: bool) -> dict:
    """``conf`` with the static-pixel filter of :mod:`showme.masks.moving` on when the masks are the
    static-background model's, where the user did not set it: the masks the run writes are the sequence's
    own to ``sfm``, which cannot tell that they are estimated. Methods that run ``sfm`` inside (the
    hybrids) take it in their ``sfm`` settings."""
    from showme.poses.base import REGISTRY

    defaults = REGISTRY.resolve(method)[0].defaults()
    if "static_filter" in defaults:
        return {"static_filter": estimated_masks, **conf}
    if "sfm" in defaults and "static_filter" not in (conf.get("sfm") or {}) and "sfm.static_filter" not in conf:
        return {**conf, "sfm.static_filter": estimated_masks}
    return conf


#: the hand lengths (wrist crease to the middle fingertip, metres) a person's can be: children's from
#: about 12 cm, the largest adults' under 23 cm; outside this band a value is taken for a wrong unit
HAND_LENGTH_RANGE_M = (0.10, 0.30)


def check_hand_length(length_m: float | None, method: str) -> None:
    """A clear error when ``length_m`` (``RunConfig.hand_length_m``) is not a hand length in metres, or when the
    stage-1 ``method`` takes no scale from the hand (a ``hand_length_m`` setting)."""
    if length_m is None:
        return
    from showme.poses.base import REGISTRY

    lo, hi = HAND_LENGTH_RANGE_M
    if not lo <= length_m <= hi:
        raise ShowmeError(f"a hand length of {100 * length_m:g} cm is not a person's", None,
                          f"give it in centimetres, {100 * lo:.0f}-{100 * hi:.0f} (the wrist crease to the tip of "
                          "the middle finger, the hand flat), e.g. --hand-length-cm 18.5")
    if "hand_length_m" not in REGISTRY.resolve(method)[0].defaults():
        raise ShowmeError(f"stage 1 '{method}' takes no metric scale from the hand, so a hand length does nothing",
                          None, "leave out --hand-length-cm, or use --poses hybrid (the default) or a hand method")


def scale_from_prior(pf) -> bool:
    """The poses' metric scale rests on the hand-length prior (an adult's mean), not a given length: the hand's
    scaling (``hand_scale``, under ``info.scale`` for ``hybrid``, in ``info`` for the hand methods) has the
    prior's error."""
    hand_scale = (pf.info.get("scale") or {}).get("hand_scale") or pf.info.get("hand_scale") or {}
    return bool(pf.metric_scale and (hand_scale.get("rel_std") or 0) > 0)


def scale_words(pf) -> str:
    """The poses' scale in words: where a metric scale comes from and its estimated error (``info.scale``)."""
    if not pf.metric_scale:
        return "scale unknown"
    sc = pf.info.get("scale") or {}
    src = sc.get("source") or "the hand"
    err = sc.get("rel_std")
    return f"metric scale from {src}" + (f", +-{100 * err:.0f}% (1 sd)" if err else "")


def _reused_sfm(method: str, conf: dict, rec: RunRecord) -> dict:
    """``conf`` with ``sfm_file`` set to the intrinsics stage's SfM run when that run's focal length was
    kept and ``method`` runs ``sfm`` inside (``hybrid``) with no ``sfm`` setting of the user's: its model is
    the one a run with that focal length fixed would map again (about half of the run's time), and its
    settings are the poses stage's but for the free focal length."""
    from showme.poses.base import REGISTRY

    path = rec.stage("intrinsics").get("sfm_file")
    if not path or not Path(path).is_file() or "sfm_file" not in REGISTRY.resolve(method)[0].defaults():
        return conf
    if any(k == "sfm" or k.startswith("sfm.") for k in conf if k != "sfm.static_filter") or "sfm_file" in conf:
        return conf
    return {**conf, "sfm_file": path}


def _poses(seq, out: Path, config: RunConfig, rec: RunRecord, key: str, method: str):
    from showme.poses.run import estimate_poses

    conf = _sfm_settings(method, dict(config.poses_conf), _estimated_masks(rec))
    if config.sleeve_rgb is not None and "sleeve_rgb" not in conf:
        conf["sleeve_rgb"] = config.sleeve_rgb
    if config.hand_length_m is not None and "hand_length_m" not in conf:
        conf["hand_length_m"] = config.hand_length_m
    conf = _reused_sfm(method, conf, rec)
    key = stage_key(key, method=method, conf=conf, settings=method_settings("poses", method, conf))
    fresh = not rec.current("poses", key)
    if fresh:
        rec.start("poses")
    t0 = time.time()
    _say(f"4. poses: {method}" + ("" if fresh else " (reusing)"))
    pf, path = estimate_poses(seq, method, out / "poses.json", conf, force=fresh)
    n = sum(T is not None for T in pf.poses.values())
    if n == 0:
        raise ShowmeError(f"stage 1 ({method}) placed no frame", path,
                          "check the masks in masks/ and that the hand is visible; try --poses sfm or hand-fixed")
    scale, prior = scale_words(pf), scale_from_prior(pf)
    _say(f"   {n}/{len(pf.poses)} frames posed, {scale}")
    if prior:
        _say("   (the size rests on an adult's mean hand: measure yours, the wrist crease to the tip of the middle "
             "finger, and give --hand-length-cm)")
    rec.done("poses", key=key, method=method, posed=n, frames=len(pf.poses), metric_scale=pf.metric_scale,
             scale=scale, scale_rel_std=(pf.info.get("scale") or {}).get("rel_std"), scale_from_prior=prior,
             file=str(path), seconds=round(time.time() - t0, 2) if fresh else rec.stage("poses").get("seconds"))
    return path, key


def _decompose(seq, poses_path: Path, out: Path, config: RunConfig, rec: RunRecord, key: str) -> None:
    """The ``decompose`` stage: the mesh split into the object, the hand and their contacts in
    ``OUT/decompose/``; an error is recorded under the stage and the run goes on (the mesh is kept)."""
    from showme.decompose import DecomposeSettings, decompose
    from showme.outputs import file_record, matches_record

    key = stage_key(key, conf=config.decompose_conf)
    folder = out / "decompose"
    st = rec.stage("decompose")
    if rec.current("decompose", key) and matches_record(folder / "object.ply", st.get("object_file")):
        _say(f"7. decompose: reusing {folder}")
        return
    rec.start("decompose")
    t0 = time.time()
    _say("7. decompose: the object, the hand and their contacts")
    mesh = out / "mesh.ply"
    refined = mesh.with_name("mesh.poses.json")
    try:
        r = decompose(seq, mesh, refined if refined.is_file() else poses_path, folder,
                      DecomposeSettings.from_dict(config.decompose_conf), work_dir=out / "work")
    except ShowmeError as e:
        rec.failed("decompose", e.one_line())
        _say(f"   decompose failed: {e.one_line()}; the mesh is kept as it is")
        return
    fingers = ", ".join(r["fingers_in_contact"]) or "none"
    _say(f"   object {folder / 'object.ply'} ({'watertight' if r['object']['watertight'] else 'not watertight'}), "
         f"hand {folder / 'hand.obj'}; fingers in contact: {fingers}")
    rec.done("decompose", key=key, folder=str(folder), fingers_in_contact=r["fingers_in_contact"],
             watertight=r["object"]["watertight"], hand_vertices=r["labels"]["hand_vertices"],
             object_vertices=r["labels"]["object_vertices"], scale_from=r["scale_from"],
             seconds=round(time.time() - t0, 2), object_file=file_record(folder / "object.ply"))


def _mesh(seq, poses_path: Path, method: str, out_mesh: Path, conf: dict, rec: RunRecord, stage: str,
          key: str) -> str:
    """The ``stage`` (preview or mesh): ``method`` on the run's poses into ``out_mesh`` and its GLB, with
    vertex colours; reused when its key (the poses' ``key`` and every setting of ``method``) is unchanged.
    Returns that key (the decompose stage's comes after it)."""
    import trimesh

    from showme.data.poses_file import read_poses
    from showme.outputs import atomic_output, file_record, matches_record
    from showme.recon.run import reconstruct
    from showme.run.colour import vertex_colours

    key = stage_key(key, method=method, conf=conf, settings=method_settings("recon", method, conf))
    glb = out_mesh.with_suffix(".glb")
    st = rec.stage(stage)
    if (rec.current(stage, key) and matches_record(out_mesh, st.get("mesh_file"))
            and matches_record(glb, st.get("glb_file"))):
        _say(f"{'5' if stage == 'preview' else '6'}. {stage}: reusing {out_mesh}")
        return key
    rec.start(stage)
    t0 = time.time()
    _say(f"{'5' if stage == 'preview' else '6'}. {stage}: {method}")
    pf = read_poses(poses_path)
    reconstruct(seq, pf, method, out=out_mesh, conf=conf, force=True)
    mesh = trimesh.load(out_mesh, process=False)
    posed = [f for f in seq.frame_ids if pf.poses.get(f) is not None]
    refined = out_mesh.with_name(out_mesh.stem + ".poses.json")
    poses = read_poses(refined).poses if refined.is_file() else pf.poses
    pick = [posed[int(i)] for i in np.linspace(0, len(posed) - 1, min(24, len(posed)))]
    mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=vertex_colours(
        mesh, [(seq.rgb(f), seq.intrinsics(f), poses[f]) for f in pick]))
    for path in (out_mesh, glb):  # each whole or not at all; the record below (written last) marks them reusable
        with atomic_output(path) as tmp:
            mesh.export(str(tmp))
    units = "m" if pf.metric_scale else "arbitrary (scale unknown)"
    ext = np.ptp(mesh.vertices, axis=0)
    _say(f"   {len(mesh.faces)} faces, extent {ext[0]:.3f} x {ext[1]:.3f} x {ext[2]:.3f} {units} -> {out_mesh}, {glb}")
    rec.done(stage, key=key, method=method, mesh=str(out_mesh), glb=str(glb), faces=int(len(mesh.faces)),
             units=units, seconds=round(time.time() - t0, 2), mesh_file=file_record(out_mesh),
             glb_file=file_record(glb))
    return key

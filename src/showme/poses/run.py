"""Running a stage-1 method on a sequence: ``showme poses``.

Writes the poses file (``showme.poses`` JSON) and, for the hand methods, the detector's keypoints as a
joints file beside it (``<poses file stem>.joints.json``). A poses file that already exists with the
same method and settings (and, for the hand methods, its joints file) is reused; both are written
atomically (:mod:`showme.outputs`), after a check that the folder can be written.
"""

from __future__ import annotations

import time
from pathlib import Path

from showme.data.joints_file import write_joints
from showme.data.poses_file import PosesFile, read_poses, write_poses
from showme.data.sequence import Sequence, open_sequence
from showme.errors import ShowmeError
from showme.log import logger
from showme.outputs import check_writable
from showme.poses.base import get_method
from showme.reuse import same_settings


def default_output(seq: Sequence, method: str) -> Path:
    return Path("estimates") / seq.seq_id / f"poses_{method}.json"


def estimate_poses(sequence: str | Path | Sequence, method: str, out: str | Path | None = None,
                   conf: dict | None = None, force: bool = False,
                   preset: str | None = None) -> tuple[PosesFile, Path]:
    """Estimate (or reuse) the poses of ``sequence`` with ``method`` (a method or ``<method>-<preset>``
    name, or ``preset`` named apart) and ``conf``'s overrides; returns the file and its path."""
    seq = sequence if isinstance(sequence, Sequence) else open_sequence(sequence)
    m = get_method(method, conf, preset)
    out = Path(out) if out is not None else default_output(seq, m.label)
    settings = {"method": m.name, **m.conf.to_dict()}
    check_writable(out.parent)
    seq.check_sizes()  # frames, masks and intrinsics agree, before any work
    joints = out.with_name(out.stem + ".joints.json")
    if out.is_file() and not force:
        try:
            old = read_poses(out, expected_sequence=seq.seq_id)
            has_joints = joints.is_file() or not hasattr(m, "joints_file")
            if old.method == m.name and same_settings(old.settings, settings) and has_joints:
                logger.info("%s: reusing %s (same settings)", seq.seq_id, out)
                return old, out
        except ShowmeError:
            pass
    t0 = time.time()
    pf = m.estimate(seq, out.parent)
    pf.info["seconds"] = round(time.time() - t0, 2)
    if m.preset is not None:
        pf.info["preset"] = m.preset
    pf.settings = settings
    write_poses(out, pf)
    if hasattr(m, "joints_file"):
        write_joints(joints, m.joints_file(seq, out.parent))
    return pf, out


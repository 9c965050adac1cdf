"""The experiment grid: what a benchmark run computes, as cells with settings hashes.

A run is described by a :class:`BenchConfig` (saved as ``bench.json`` in the run
folder). It expands into cells: one ``poses`` cell per sequence and pose method
(the stage-1 estimate, scored against the GT poses, and the detector's keypoints
against the GT keypoints for the hand methods) and one ``recon`` cell per
sequence, pose method and reconstruction method (stage 2 from that cell's poses,
scored against the GT scan). Each cell's ``settings_hash`` covers everything its
result depends on: the sequence's files (a fingerprint of names, sizes and
modification times), the methods and their settings, the evaluation settings,
and for a ``recon`` cell the hash of the ``poses`` cell it reads. Outputs live
under ``RUN_DIR/cache/<sequence>/`` in files named by that hash, so a pose file
is computed once and read by every reconstruction method, and a rerun redoes
only cells whose hash is new.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from showme.errors import ShowmeError
from showme.reuse import settings_digest

DEFAULT_POSES = ("gt", "sfm", "hand-fixed", "hybrid")
DEFAULT_RECON = ("vh", "fdr", "sdf")


@dataclass
class BenchConfig:
    """Everything a benchmark run computes (saved beside its results as ``bench.json``).

    Attributes:
        data_dir: a dataset root (sequences as sub-folders) or one sequence folder, in the SHOWMe layout.
        poses: stage-1 methods (``gt`` gives the oracle rows).
        recon: stage-2 methods.
        sequences: sequence ids to run (``None``: all).
        poses_conf / recon_conf: per-method setting overrides, ``{method: {key: value}}``.
        estimated_masks: mask source for stage 2 from estimated poses (default ``auto``: the chain of
            ``showme.masks`` that stage 1 uses too: the sequence's own label masks, else the
            static-background model; ``background`` forces the latter, for masks not from GT on
            synthetic data); from GT poses stage 2 uses ``gt_masks`` (``auto`` too).
        eval_samples / eval_seed: surface samples and seed of the reconstruction scores.
        estimated_align: alignment of meshes made from estimated poses before scoring (``icp``: the
            trajectory's alignment to GT refined by ICP, as the paper; ``poses``: that alignment only).
        max_pairs: relative-pose pairs per sequence (a seeded subset beyond it).
        decompose: each reconstruction also split into the object, the hand and their contacts
            (``showme decompose``, settings ``decompose_conf``) and scored (``showme evaluate decompose``).
    """

    data_dir: str
    poses: list[str] = field(default_factory=lambda: list(DEFAULT_POSES))
    recon: list[str] = field(default_factory=lambda: list(DEFAULT_RECON))
    sequences: list[str] | None = None
    poses_conf: dict[str, dict] = field(default_factory=dict)
    recon_conf: dict[str, dict] = field(default_factory=dict)
    estimated_masks: str = "auto"
    gt_masks: str = "auto"
    eval_samples: int = 200_000
    eval_seed: int = 0
    estimated_align: str = "icp"
    max_pairs: int = 20_000
    decompose: bool = False
    decompose_conf: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> BenchConfig:
        known = {k: v for k, v in data.items() if k in cls.__dataclass_fields__}
        return cls(**known)

    def check(self) -> None:
        """Unknown method names or settings give a one-line error before anything runs."""
        from showme.poses.base import get_method as pose_method
        from showme.recon.base import get_method as recon_method

        if not self.poses:
            raise ShowmeError("no pose method given", None, "pass --poses gt,hybrid (for example)")
        for m in self.poses:
            pose_method(m, self.poses_conf.get(m))
        for m in self.recon:
            recon_method(m, self.recon_conf.get(m))
        if self.estimated_align not in ("icp", "poses"):
            raise ShowmeError(f"unknown alignment '{self.estimated_align}'", None, "use icp or poses")


@dataclass
class Cell:
    """One unit of work: ``kind`` ``poses`` (``recon_method`` None) or ``recon``; ``deps`` are cell ids."""

    kind: str
    sequence: str
    seq_dir: str
    poses_method: str
    recon_method: str | None
    settings: dict
    settings_hash: str
    deps: list[str] = field(default_factory=list)

    @property
    def cell_id(self) -> str:
        parts = [self.kind, self.sequence, self.poses_method] + ([self.recon_method] if self.recon_method else [])
        return "/".join(parts)

    def output(self, run_dir: str | Path) -> Path:
        """The cell's main output file under ``run_dir/cache/<sequence>/``, named by its settings hash."""
        base = Path(run_dir) / "cache" / self.sequence
        if self.kind == "poses":
            return base / f"poses_{self.poses_method}_{self.settings_hash[:10]}.json"
        return base / f"recon_{self.recon_method}_{self.poses_method}_{self.settings_hash[:10]}.ply"

    def to_json(self) -> dict:
        return {**asdict(self), "cell_id": self.cell_id}


def settings_hash(obj) -> str:
    """The full settings digest of a cell (:func:`showme.reuse.settings_digest`)."""
    return settings_digest(obj)


def sequence_fingerprint(seq_dir: str | Path) -> str:
    """A hash of the names, sizes and modification times of every file of a sequence folder."""
    entries = []
    root = Path(seq_dir)
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for name in sorted(filenames):
            st = os.stat(os.path.join(dirpath, name))
            entries.append((os.path.relpath(os.path.join(dirpath, name), root), st.st_size, st.st_mtime_ns))
    return settings_hash(entries)


def plan_cells(config: BenchConfig, sequences: list[tuple[str, str, str]]) -> list[Cell]:
    """The cells of ``config`` over ``sequences`` (``(seq_id, seq_dir, fingerprint)``), poses cells first."""
    from showme.poses.base import get_method as pose_method
    from showme.recon.base import get_method as recon_method

    cells: list[Cell] = []
    recon_cells: list[Cell] = []
    for seq_id, seq_dir, fp in sequences:
        for pm in config.poses:
            pconf = pose_method(pm, config.poses_conf.get(pm)).conf.to_dict()
            ps = {"sequence": seq_id, "fingerprint": fp, "method": pm, "conf": pconf, "max_pairs": config.max_pairs}
            pcell = Cell("poses", seq_id, seq_dir, pm, None, ps, settings_hash(ps))
            cells.append(pcell)
            for rm in config.recon:
                rconf = recon_method(rm, config.recon_conf.get(rm)).conf.to_dict()
                rs = {"poses_hash": pcell.settings_hash, "method": rm, "conf": rconf,
                      "masks": config.gt_masks if pm == "gt" else config.estimated_masks,
                      "align": "none" if pm == "gt" else config.estimated_align,
                      "eval_samples": config.eval_samples, "eval_seed": config.eval_seed}
                if config.decompose:  # only then: the cells of a run without it keep their hashes
                    from showme.decompose import DecomposeSettings

                    rs["decompose"] = DecomposeSettings.from_dict(config.decompose_conf).to_dict()
                recon_cells.append(Cell("recon", seq_id, seq_dir, pm, rm, rs, settings_hash(rs), [pcell.cell_id]))
    return cells + recon_cells

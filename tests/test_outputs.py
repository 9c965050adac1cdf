"""Atomic outputs, write errors as one line before the work, and reuse only of the file recorded."""

from __future__ import annotations

import pytest

from showme.errors import ShowmeError
from showme.outputs import atomic_output, check_writable, file_record, matches_record, write_text


def test_an_interrupted_write_leaves_the_old_file_and_no_partial_one(tmp_path):
    target = tmp_path / "out" / "mesh.ply"
    write_text(target, "old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(target) as tmp:
            assert tmp.parent == target.parent and tmp.suffix == ".ply" and tmp != target
            tmp.write_text("half of the new")
            raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert sorted(p.name for p in target.parent.iterdir()) == ["mesh.ply"]
    with atomic_output(target) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new" and len(list(target.parent.iterdir())) == 1


def test_an_output_below_a_regular_file_is_one_line_naming_it(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(ShowmeError) as e:
        write_text(blocker / "sub" / "poses.json", "{}")
    line = e.value.one_line()
    assert "\n" not in line and str(blocker / "sub") in line and "writable" in line
    with pytest.raises(ShowmeError, match="cannot write into the output folder|cannot create the output folder"):
        check_writable(blocker / "sub")
    assert check_writable(tmp_path / "new" / "dir").is_dir()


def test_a_record_matches_only_the_file_it_was_made_from(tmp_path):
    f = tmp_path / "m.ply"
    f.write_bytes(b"abc" * 100)
    rec = file_record(f)
    assert rec["size"] == 300 and matches_record(f, rec)
    f.write_bytes(b"abc" * 50)  # a file written in part
    assert not matches_record(f, rec) and not matches_record(tmp_path / "none.ply", rec)
    assert not matches_record(f, None)


def test_a_mesh_cut_short_after_its_run_is_computed_again(full_seq, tmp_path):
    from showme.recon.run import reconstruct

    out = tmp_path / "mesh.ply"
    first, _ = reconstruct(full_seq, "gt", "vh", out, {"resolution": 32, "coarse": 16})
    assert first is not None
    again, _ = reconstruct(full_seq, "gt", "vh", out, {"resolution": 32, "coarse": 16})
    assert again is None  # the same settings and the same file: reused
    data = out.read_bytes()
    out.write_bytes(data[: len(data) // 3])
    redone, _ = reconstruct(full_seq, "gt", "vh", out, {"resolution": 32, "coarse": 16})
    assert redone is not None and out.read_bytes() == data


def test_stage_commands_refuse_an_unwritable_folder_before_the_work(full_seq, tmp_path):
    from showme.poses.run import estimate_poses
    from showme.recon.run import reconstruct

    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(ShowmeError, match="output folder"):
        estimate_poses(full_seq, "gt", blocker / "p.json")
    with pytest.raises(ShowmeError, match="output folder"):
        reconstruct(full_seq, "gt", "vh", blocker / "m.ply", {"resolution": 32})


def test_a_killed_writer_leaves_no_litter_for_long(tmp_path):
    """The temporary file of a process that no longer runs is removed by the next write of the same
    output; another output's is left alone."""
    import subprocess
    import sys

    from showme.outputs import write_text

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".out.{pid}.partial.txt"
    stale.write_text("half")
    other = tmp_path / f".other.{pid}.partial.txt"  # another output's: not this one's to remove
    other.write_text("half")
    write_text(tmp_path / "out.txt", "whole")
    assert not stale.exists() and other.exists() and (tmp_path / "out.txt").read_text() == "whole"


def test_an_interrupted_png_or_depth_write_keeps_the_old_file(tmp_path, monkeypatch):
    """Masks, frames and depth maps (``write_png``, ``SequenceWriter.write_depth``) go through the same
    rename: a stop in the middle of the encoder leaves the previous file as it was, and no partial one."""
    import numpy as np
    from PIL import Image

    from showme.data.images import read_label_mask, write_png
    from showme.data.writer import SequenceWriter

    png = tmp_path / "masks" / "000000.png"
    old = np.full((4, 6), 2, np.uint8)
    write_png(png, old)
    real_save = Image.Image.save

    def half_then_stop(self, fp, *args, **kwargs):
        real_save(self, fp, *args, **kwargs)
        with open(fp, "r+b") as f:
            f.truncate(10)
        raise KeyboardInterrupt

    monkeypatch.setattr(Image.Image, "save", half_then_stop)
    with pytest.raises(KeyboardInterrupt):
        write_png(png, np.zeros((4, 6), np.uint8))
    monkeypatch.setattr(Image.Image, "save", real_save)
    assert (read_label_mask(png) == old).all() and sorted(p.name for p in png.parent.iterdir()) == ["000000.png"]

    writer = SequenceWriter(tmp_path / "seq")
    path = writer.write_depth("000000", np.ones((4, 6), np.float32))
    monkeypatch.setattr(np, "savez_compressed", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt))
    with pytest.raises(KeyboardInterrupt):
        writer.write_depth("000000", np.zeros((4, 6), np.float32))
    monkeypatch.undo()
    with np.load(path) as z:
        assert (z["depth"] == 1).all()
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]

"""Bad input found before the work: each case of the table is a copy of a small sequence broken one way,
the command a user would run on it, and the one-line error it must give (exit code 2, naming the file,
with a fix), never a traceback or a silent wrong result.

| case | command | message (the file it names) |
|---|---|---|
| one mask at another resolution | `reconstruct --poses gt --method vh`; `poses --method sfm / hand-fixed / hybrid` | mask is WxH but the frames are WxH (the mask) |
| every mask at another resolution | the same commands | the same, for the first mask read |
| a frame of another size | the same commands | frame is WxH but the intrinsics (...) are for WxH (the frame) |
| homesh.obj cut inside its vertices | `evaluate recon` | the OBJ file has texture coordinates or a material but no faces, or ends inside a 'v' record (the mesh) |
| homesh.obj cut inside a face line | `evaluate recon` | the OBJ file ends inside a 'f' record (the mesh) |
| homesh.obj cut inside a vertex line | `validate` | the same, in its report (exit 1) |
| no icp_res/ folder | `reconstruct --poses gt` | the sequence has no GT poses (the icp_res folder) |
| a path that does not exist | `validate` | no such folder (exit 2) |
| Ctrl-C (also inside a finaliser) | any command | interrupted; the files already written are complete (exit 130) |
| a corrupt frame, a broken intrinsics.json | `validate` | each listed once, each with a fix |
| every mask empty | `validate` | every mask (N) is empty: no hand (1) or object (2) pixel |
| homesh.obj cut at 40 random bytes | (the reader) | an error for at least 36 (measured 37); the rest log a warning |
"""

import shutil

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from showme.cli import app
from showme.data import open_sequence

runner = CliRunner()


def _one_line_error(result, names: str, says: str) -> None:
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("showme: error: "), lines
    assert names in lines[0] and says in lines[0] and "fix:" in lines[0], lines[0]


@pytest.fixture()
def seq_copy(full_seq, tmp_path):
    dst = tmp_path / full_seq.name
    shutil.copytree(full_seq, dst)
    return open_sequence(dst)


def _resize(path, size):
    with Image.open(path) as im:
        im.resize(size, Image.NEAREST).save(path)


#: the stage commands a size problem must stop before any work (each writes OUT in the test's folder)
STAGE_COMMANDS = {
    "reconstruct": ["reconstruct", "{seq}", "--poses", "gt", "--method", "vh", "--out", "{out}/m.ply"],
    "poses sfm": ["poses", "{seq}", "--method", "sfm", "--out", "{out}/p.json"],
    "poses hand-fixed": ["poses", "{seq}", "--method", "hand-fixed", "--out", "{out}/p.json"],
    "poses hybrid": ["poses", "{seq}", "--method", "hybrid", "--out", "{out}/p.json"],
}


def _stage_command(name, seq, out):
    return [a.format(seq=seq.path, out=out) for a in STAGE_COMMANDS[name]]


@pytest.mark.parametrize("command", list(STAGE_COMMANDS))
@pytest.mark.parametrize("which", ["one", "all"])
def test_masks_of_another_resolution(seq_copy, tmp_path, which, command):
    fids = seq_copy.frame_ids if which == "all" else [seq_copy.frame_ids[2]]
    w, h = seq_copy.intrinsics().width, seq_copy.intrinsics().height
    for fid in fids:
        _resize(seq_copy.path / "masks" / f"{fid}.png", (w // 2, h // 2))
    out = tmp_path / "out"
    r = runner.invoke(app, _stage_command(command, seq_copy, out))
    first = str(seq_copy.path / "masks" / f"{fids[0]}.png")
    _one_line_error(r, first if which == "one" else "/masks/", f"mask is {w // 2}x{h // 2} but the frames are {w}x{h}")
    assert not out.exists() or not any(out.iterdir())  # stopped before any work: nothing written


@pytest.mark.parametrize("command", list(STAGE_COMMANDS))
def test_a_frame_of_another_size(seq_copy, tmp_path, command):
    fid = seq_copy.frame_ids[3]
    w, h = seq_copy.intrinsics().width, seq_copy.intrinsics().height
    _resize(seq_copy.rgb_path(fid), (w * 2, h * 2))
    out = tmp_path / "out"
    r = runner.invoke(app, _stage_command(command, seq_copy, out))
    _one_line_error(r, str(seq_copy.rgb_path(fid)), f"frame is {w * 2}x{h * 2} but the intrinsics")
    assert not out.exists() or not any(out.iterdir())


def _obj_cut(src, dst, keep_lines):
    lines = src.read_bytes().split(b"\n")
    dst.write_bytes(b"\n".join(lines[:keep_lines]) + b"\n")


@pytest.mark.parametrize("where", ["vertices", "faces", "mid-line"])
def test_a_truncated_obj_is_not_scored_as_a_fragment(where, tmp_path):
    """A textured hand-object OBJ (vertices, texture coordinates, then faces), cut three ways: every cut
    is an error naming the file, where the reader used to load the fragment and score against it."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    uv = np.c_[mesh.vertices[:, 0], mesh.vertices[:, 1]] * 5 + 0.5
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv)
    full = tmp_path / "homesh.obj"
    mesh.export(str(full))
    text = full.read_bytes()
    cut = tmp_path / "cut" / "homesh.obj"
    cut.parent.mkdir()
    lines = text.split(b"\n")
    first_face = next(i for i, line in enumerate(lines) if line.startswith(b"f "))
    if where == "vertices":
        _obj_cut(full, cut, first_face // 3)
        says = "the OBJ file"
    elif where == "faces":  # inside a face line, after its first vertex reference and a half
        start = text.index(b"\nf ", text.index(b"\nf ") + (len(text) - text.index(b"\nf ")) // 5)
        line = text[start + 1:text.index(b"\n", start + 1)]
        cut.write_bytes(text[:start + 1 + line.index(b" ", 2) + 3])
        says = "ends inside a 'f' record"
    else:
        cut.write_bytes(text[: text.index(b"\nv ", len(text) // 8) + 6])  # inside a vertex line
        says = "ends inside a 'v' record"
    r = runner.invoke(app, ["evaluate", "recon", "--pred", str(full), "--gt", str(cut)])
    _one_line_error(r, str(cut), says)
    ok = runner.invoke(app, ["evaluate", "recon", "--pred", str(full), "--gt", str(full), "--json"])
    assert ok.exit_code == 0, ok.output


def test_random_cuts_of_an_obj_are_caught(tmp_path):
    """An OBJ cut at 40 seeded random byte offsets (an interrupted copy): the reader refuses at least 36
    of them (measured 37: the others end on a line that looks complete and log a warning)."""
    import trimesh

    from showme.data.meshes import load_geometry
    from showme.errors import ShowmeError

    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    mesh.visual = trimesh.visual.TextureVisuals(uv=mesh.vertices[:, :2] * 5 + 0.5)
    full = tmp_path / "full.obj"
    mesh.export(str(full))
    text = full.read_bytes()
    assert len(load_geometry(full).vertices) == len(mesh.vertices)
    refused = 0
    for k, frac in enumerate(np.random.default_rng(0).uniform(0.02, 0.999, 40)):
        cut = tmp_path / f"cut{k}.obj"
        cut.write_bytes(text[:int(len(text) * frac)])
        try:
            load_geometry(cut)
        except ShowmeError as e:
            assert str(cut) in str(e)
            refused += 1
    assert refused >= 36, refused


def test_validate_flags_a_truncated_hand_object_mesh(seq_copy):
    ho = seq_copy.mesh_path("ho")
    assert ho.suffix == ".obj"
    text = ho.read_bytes()
    ho.write_bytes(text[: text.index(b"\nv ", len(text) // 3) + 7])
    r = runner.invoke(app, ["validate", str(seq_copy.path)])
    assert r.exit_code != 0 and "Traceback" not in r.output
    assert str(ho) in r.output and "ends inside a 'v' record" in r.output, r.output


def test_gt_poses_without_icp_res_name_the_folder(seq_copy, tmp_path):
    shutil.rmtree(seq_copy.path / "icp_res")
    r = runner.invoke(app, ["reconstruct", str(seq_copy.path), "--poses", "gt", "--method", "vh",
                            "--out", str(tmp_path / "m.ply")])
    _one_line_error(r, str(seq_copy.path / "icp_res"), "has no GT poses")


def test_validate_on_a_missing_path_is_a_usage_error(tmp_path):
    r = runner.invoke(app, ["validate", str(tmp_path / "nowhere")])
    _one_line_error(r, str(tmp_path / "nowhere"), "no such folder")


def test_an_interrupt_says_what_is_kept(monkeypatch, full_seq):
    """Ctrl-C during a command: exit code 130 and one line saying the written files are complete."""
    import showme.data.validate as validate

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(validate, "validate_path", interrupted)
    r = runner.invoke(app, ["validate", str(full_seq)])
    assert r.exit_code == 130 and "Traceback" not in r.output
    assert "interrupted" in r.stderr and "complete" in r.stderr


def _validate(path):
    import json

    r = runner.invoke(app, ["validate", str(path), "--json"])
    assert "Traceback" not in r.output, r.output
    return r.exit_code, json.loads(r.stdout)["sequences"][0]["problems"]


def test_validate_lists_each_problem_once_with_a_fix(seq_copy):
    """A corrupt frame is one problem (not also a 'mask without an RGB frame'), a bad intrinsics.json
    one (not also 'not valid JSON'), and every problem says how to fix it."""
    fid = seq_copy.frame_ids[1]
    seq_copy.rgb_path(fid).write_bytes(b"not a png")
    (seq_copy.path / "intrinsics.json").write_text("{ broken")
    code, problems = _validate(seq_copy.path)
    assert code == 1
    files = [p["file"] for p in problems]
    assert files.count(str(seq_copy.path / "intrinsics.json")) == 1, problems
    assert str(seq_copy.rgb_path(fid)) in files
    assert not any("mask without an RGB frame" in p["problem"] for p in problems), problems
    assert all("fix:" in p["problem"] for p in problems), problems


def test_validate_finds_masks_that_are_all_empty(seq_copy):
    for fid in seq_copy.frame_ids:
        path = seq_copy.path / "masks" / f"{fid}.png"
        if path.is_file():
            with Image.open(path) as im:
                size = im.size
            Image.fromarray(np.zeros(size[::-1], np.uint8)).save(path)
    code, problems = _validate(seq_copy.path)
    assert code == 1 and any("every mask" in p["problem"] and "is empty" in p["problem"] for p in problems), problems

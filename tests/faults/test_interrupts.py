"""Interrupts during a run and during the write of its output: the next run never reuses a partial
file, and ends with the result of an uninterrupted run.

`showme reconstruct --method vh --force` over an existing mesh, and `showme poses --method gt`, are
stopped 20 times each (4 in the quick suite, 2 for `showme run`) at a seeded random moment (SIGKILL and
SIGINT in turn) between a fifth of an uninterrupted run's time and its end (a run that ends first is
started again, with that time shortened); in the child the rename that puts
a written file in place is slowed down (0.4 s), so that many stops land while a file is written. After
each stop, the mesh on disk is one the next run would reuse only if it is whole (its settings record
matches its size and digest, and it is the mesh of an uninterrupted run), and a poses file is absent
or whole; a run without --force at the end gives the uninterrupted mesh.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

CHILD = r"""
import os, sys, time
import showme.outputs as outputs
real = os.replace
def slow_replace(a, b):  # the written file waits before it is put in place: a stop can land in between
    time.sleep(float(os.environ["SHOWME_TEST_SLOW_RENAME_S"]))
    real(a, b)
outputs.os.replace = slow_replace
from showme.cli import app
app(sys.argv[1:], prog_name="showme")
"""


def _start(args, slow_s):
    env = {**os.environ, "SHOWME_TEST_SLOW_RENAME_S": str(slow_s)}
    return subprocess.Popen([sys.executable, "-c", CHILD, *map(str, args)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _reusable_mesh(out):
    """The mesh the next run would reuse (the settings record marks it and its file matches), or None."""
    from showme.outputs import matches_record
    from showme.recon.run import settings_path

    sp = settings_path(out)
    if not (out.is_file() and sp.is_file()):
        return None
    try:
        record = json.loads(sp.read_text())
    except ValueError:
        return None
    return out if matches_record(out, record.get("mesh_file")) else None


def _stopped_runs(start, repetitions: int, duration: float, rng):
    """Start a run (``start()``, a Popen) and stop it at a random moment within ``duration``, until
    ``repetitions`` runs have been stopped (SIGKILL and SIGINT in turn), at most ``3 * repetitions``
    starts; yields each process after it ended. A run that ends before its
    stop (the machine got faster: another job beside it ended) shortens ``duration`` to what it slept."""
    stopped = 0
    for _ in range(3 * repetitions):
        if stopped == repetitions:
            return
        proc = start()
        slept = float(rng.uniform(0.2, 1.0)) * duration
        time.sleep(slept)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL if stopped % 2 == 0 else signal.SIGINT)
            stopped += 1
        else:
            duration = min(duration, slept)
        proc.wait(timeout=300)
        yield proc
    assert stopped == repetitions, f"{stopped} of {repetitions} runs stopped in {3 * repetitions} starts"


@pytest.mark.parametrize("repetitions", [4, pytest.param(20, marks=pytest.mark.slow)])
def test_stops_during_the_run_and_the_write_never_leave_a_reusable_partial(full_seq, tmp_path, repetitions):
    from showme.data.meshes import load_geometry

    out = tmp_path / "mesh.ply"
    args = ["reconstruct", full_seq, "--poses", "gt", "--method", "vh", "--out", out, "--force"]
    t0 = time.perf_counter()
    ref = _start(args, 0.4)
    assert ref.wait(timeout=300) == 0, ref.stderr.read()
    duration = time.perf_counter() - t0
    reference = load_geometry(out, units="none")
    rng = np.random.default_rng(7)
    for proc in _stopped_runs(lambda: _start(args, 0.4), repetitions, duration, rng):
        err = proc.stderr.read()
        assert "Traceback" not in err, err
        if proc.returncode == 130:
            assert "interrupted" in err
        mesh = _reusable_mesh(out)
        if mesh is not None:  # what the next run would reuse is whole: the mesh of an uninterrupted run
            got = load_geometry(mesh, units="none")
            assert len(got.faces) == len(reference.faces) and np.allclose(got.vertices, reference.vertices)
    final = subprocess.run([sys.executable, "-m", "showme", *map(str, args[:-1])], capture_output=True, text=True,
                           timeout=300)
    assert final.returncode == 0, final.stderr
    got = load_geometry(out, units="none")
    assert len(got.faces) == len(reference.faces) and np.allclose(got.vertices, reference.vertices)


@pytest.mark.parametrize("repetitions", [4, pytest.param(20, marks=pytest.mark.slow)])
def test_stops_of_showme_poses_never_leave_a_partial_poses_file(full_seq, tmp_path, repetitions):
    """The same for stage 1 (`showme poses --method gt --force`, the write slowed likewise): after every
    stop the poses file on disk is absent or whole (it reads, and is the file of an uninterrupted run)."""
    from showme.data.poses_file import read_poses

    out = tmp_path / "poses.json"
    args = ["poses", full_seq, "--method", "gt", "--out", out, "--force"]
    t0 = time.perf_counter()
    ref = _start(args, 0.4)
    assert ref.wait(timeout=300) == 0, ref.stderr.read()
    duration = time.perf_counter() - t0
    reference = read_poses(out)
    rng = np.random.default_rng(11)

    def start():
        out.unlink(missing_ok=True)
        return _start(args, 0.4)

    for proc in _stopped_runs(start, repetitions, duration, rng):
        assert "Traceback" not in proc.stderr.read()
        if out.exists():
            got = read_poses(out)
            assert got.poses.keys() == reference.poses.keys()
            assert all((a is None and reference.poses[f] is None) or np.allclose(a, reference.poses[f])
                       for f, a in got.poses.items())


@pytest.fixture(scope="module")
def small_hand_seq(tmp_path_factory):
    """A 12-frame 320x180 sequence with a visible hand (``showme run`` checks for one)."""
    from showme.synth.generate import SequenceSpec, SynthConfig, generate_dataset

    cfg = SynthConfig(sequences=1, frames=12, width=320, height=180, seed=11, depth_noise=False,
                      specs=[SequenceSpec("cube", "textured", "use", skin_tone=1, sleeve_color=0)])
    return generate_dataset(tmp_path_factory.mktemp("small_hand_seq"), cfg)[0]


@pytest.mark.parametrize("repetitions", [2, pytest.param(20, marks=pytest.mark.slow)])  # 2: six runs of ~30 s
def test_stops_of_showme_run_never_leave_a_stage_marked_done_over_partial_files(small_hand_seq, tmp_path,
                                                                                 repetitions):
    """`showme run` over a finished output with another mesh setting (so its mesh stage and report are
    computed again), stopped at a seeded random moment, the writes slowed likewise; then the first
    command again. After every stop, run.json reads and a mesh stage it marks done has the files its
    record describes; the rerun never reuses a partial mesh: it ends with the uninterrupted run's mesh."""
    import shutil

    from showme.data.meshes import load_geometry
    from showme.outputs import matches_record

    ref_out, out = tmp_path / "reference", tmp_path / "out"
    # without the decompose stage (a minute or more here): the stops land in the stages this test checks
    base = ["run", small_hand_seq, "--poses", "gt", "--recon", "vh", "--no-preview", "--no-decompose"]
    first, other = [*base, "--set", "vh.resolution=64"], [*base, "--set", "vh.resolution=48"]
    ref = _start([*first, "--out", ref_out], 0.0)
    assert ref.wait(timeout=300) == 0, ref.stderr.read()
    reference = load_geometry(ref_out / "mesh.ply", units="none")
    shutil.copytree(ref_out, tmp_path / "timing")  # the stops spread over the time of the run they stop
    t0 = time.perf_counter()
    timing = _start([*other, "--out", tmp_path / "timing"], 0.4)
    assert timing.wait(timeout=300) == 0, timing.stderr.read()
    duration = time.perf_counter() - t0
    rng = np.random.default_rng(5)

    def start():
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(ref_out, out)
        return _start([*other, "--out", out], 0.4)

    for k, proc in enumerate(_stopped_runs(start, repetitions, duration, rng)):
        err = proc.stderr.read()
        assert "Traceback" not in err, err
        stages = json.loads((out / "run.json").read_text())["stages"]
        mesh = stages.get("mesh", {})
        if mesh.get("status") == "done":
            assert matches_record(out / "mesh.ply", mesh.get("mesh_file")), k
            assert matches_record(out / "mesh.glb", mesh.get("glb_file")), k
        rerun = _start([*first, "--out", out], 0.0)
        assert rerun.wait(timeout=300) == 0, rerun.stderr.read()
        got = load_geometry(out / "mesh.ply", units="none")
        assert len(got.faces) == len(reference.faces) and np.allclose(got.vertices, reference.vertices), k


def test_an_interrupt_that_a_library_turns_into_another_error_still_ends_as_an_interrupt(capsys):
    """Like trimesh, which keeps the exception raised while it imports an optional part and fails with a
    TypeError when that part is used: the command still ends with the interrupt's line and code 130."""
    import os

    import typer

    from showme.cli import INTERRUPTED, _friendly

    # the handler the process started with (Python's default, or SIG_IGN under a shell that started it in
    # the background)
    before = signal.getsignal(signal.SIGINT)

    def command():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)  # the handler runs here
        except BaseException as e:
            kept = e
        return kept | None  # TypeError, as trimesh's `Path3D | None`

    with pytest.raises(typer.Exit) as stopped:
        _friendly(command)()
    assert stopped.value.exit_code == 130 and INTERRUPTED in capsys.readouterr().err

    def failing():
        raise TypeError("a plain bug")

    with pytest.raises(TypeError):  # without an interrupt an error is not taken for one
        _friendly(failing)()
    assert signal.getsignal(signal.SIGINT) is before  # the handler put back


def test_an_interrupt_outside_the_command_itself_ends_with_the_line_and_130_not_a_traceback(monkeypatch, capsys):
    """A Ctrl-C while click parses the arguments, or while it exits after the command returned (outside
    `_friendly`'s handler; one of the quick suite's random stops of `showme poses` landed there on
    2026-12-23), ends as any interrupt does."""
    import typer.main

    from showme.cli import INTERRUPTED, app

    def dispatch(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(typer.main, "get_command", lambda typer_app: dispatch)
    with pytest.raises(SystemExit) as stopped:
        app(["info", "anything"])
    err = capsys.readouterr().err
    assert stopped.value.code == 130 and INTERRUPTED in err and "Traceback" not in err

"""`showme bench`: a small grid completes, failures are recorded, reruns do only what changed,
a run killed with SIGKILL resumes to the same database, the ray executor agrees with the local one."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from showme.bench.grid import plan_cells, sequence_fingerprint
from showme.bench.runner import run_bench
from showme.bench.store import ResultsStore
from showme.errors import ShowmeError

from .conftest import BAD_SEQ, comparable, small_config


@pytest.fixture(scope="module")
def local_run(bench_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("run_local")
    summary = run_bench(small_config(bench_data), out, executor="local", workers=2, live=False)
    return out, summary


def test_small_grid_completes_and_records_every_cell(local_run, bench_data):
    out, summary = local_run
    assert summary["cells"] == 3 * 2 + 3 * 2 and summary["ran"] == 12
    rows = {r["cell_id"]: r for r in ResultsStore(out).cells()}
    assert len(rows) == 12
    for seq in ("20230101000000", "20230101000001"):
        gt = rows[f"recon/{seq}/gt/vh"]
        assert gt["status"] == "ok" and 30 < gt["fscore_5mm"] <= 100 and gt["acc_cm"] < 1.5
        assert Path(gt["outputs"]["mesh"]).is_file() and gt["wall_s"] > 0 and gt["peak_mem_mb"] > 50
        assert rows[f"poses/{seq}/gt"]["rot_err_deg"] < 1e-6
    # the bad sequence: its poses are fine, its reconstruction fails with a one-line error naming the masks
    bad = rows[f"recon/{BAD_SEQ}/gt/vh"]
    assert bad["status"] == "failed" and "mask" in bad["error"] and bad["fscore_5mm"] == 0.0
    assert bad["metrics"]["reconstructed"] is False
    # the capsule hand of the fixture is not a hand to MediaPipe: no poses, so stage 2 fails, recorded
    hf = rows["recon/20230101000000/hand-fixed/vh"]
    assert rows["poses/20230101000000/hand-fixed"]["detection_rate"] == 0.0
    assert hf["status"] == "failed" and "no frame of the sequence has a pose" in hf["error"]
    assert (out / "bench.json").is_file()
    seqs = ResultsStore(out).sequences()
    assert set(seqs) == {"20230101000000", "20230101000001", BAD_SEQ} and seqs[BAD_SEQ]["size_class"] == "large"


def test_rerun_does_only_what_changed(local_run, bench_data, tmp_path):
    out, _ = local_run
    again = run_bench(small_config(bench_data), out, executor="inline", live=False)
    assert again["ran"] == 0 and again["reused"] == 12
    # new vh settings: only the six reconstruction cells are redone, the pose files are reused
    t0 = time.time()
    changed = run_bench(small_config(bench_data, recon_conf={"vh": {"resolution": 40}}), out, executor="inline",
                        live=False)
    assert changed["ran"] == 6 and changed["reused"] == 6
    rows = {r["cell_id"]: r for r in ResultsStore(out).cells()}
    redone = [r for r in rows.values() if r["finished_at"] > t0]
    assert len(redone) == 6 and all(r["kind"] == "recon" for r in redone)
    # back to the first settings for the other tests of this module
    run_bench(small_config(bench_data), out, executor="inline", live=False)


def test_settings_hash_covers_sequence_files_and_methods(bench_data):
    seq = str(bench_data / "20230101000000")
    fp = sequence_fingerprint(seq)
    a = plan_cells(small_config(bench_data), [("20230101000000", seq, fp)])
    b = plan_cells(small_config(bench_data), [("20230101000000", seq, fp + "x")])
    c = plan_cells(small_config(bench_data, recon_conf={"vh": {"resolution": 64}}), [("20230101000000", seq, fp)])
    assert [x.settings_hash for x in a] != [x.settings_hash for x in b]
    assert [x.settings_hash for x in a if x.kind == "poses"] == [x.settings_hash for x in c if x.kind == "poses"]
    assert [x.settings_hash for x in a if x.kind == "recon"] != [x.settings_hash for x in c if x.kind == "recon"]
    assert all(x.deps == [f"poses/20230101000000/{x.poses_method}"] for x in a if x.kind == "recon")


def _bench_cmd(data: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "showme", "bench", str(data), "--poses", "gt,hand-fixed", "--recon", "vh",
            "--set", "vh.resolution=48", "--eval-samples", "20000", "--out", str(out), "--no-report",
            "--workers", "1", *extra]


@pytest.mark.slow
def test_sigkill_resumes_to_the_same_database(bench_data, tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(_bench_cmd(bench_data, out),
                            env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = out / "results.sqlite"
    deadline = time.time() + 240
    done = 0
    while time.time() < deadline and proc.poll() is None:
        if db.is_file():
            try:
                with sqlite3.connect(db) as con:
                    done = con.execute("SELECT COUNT(*) FROM cells WHERE status != 'running'").fetchone()[0]
            except sqlite3.Error:
                done = 0
            if done >= 2:
                break
        time.sleep(0.1)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed = ResultsStore(out).cells()
    assert 2 <= len([r for r in killed if r["status"] != "running"]) < 12
    res = subprocess.run(_bench_cmd(bench_data, out), env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "reused" in res.stdout
    # the reference: the same command, uninterrupted (same workers and threads, so the same floating point)
    ref_out = tmp_path / "ref"
    ref = subprocess.run(_bench_cmd(bench_data, ref_out), env=env, capture_output=True, text=True, timeout=600)
    assert ref.returncode == 0, ref.stderr[-2000:]
    assert comparable(ResultsStore(out).cells()) == comparable(ResultsStore(ref_out).cells())


@pytest.mark.slow
def test_ray_executor_gives_the_same_results(local_run, bench_data, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    summary = run_bench(small_config(bench_data), out, executor="ray", workers=2, live=False)
    assert summary["ran"] == 12
    ref_out, _ = local_run
    assert comparable(ResultsStore(out).cells()) == comparable(ResultsStore(ref_out).cells())


def test_ray_missing_names_the_extra(monkeypatch, bench_data, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ShowmeError, match=r"showme\[ray\]"):
        run_bench(small_config(bench_data), tmp_path / "r", executor="ray", live=False)


def test_bad_input_gives_one_line_errors(bench_data, tmp_path):
    with pytest.raises(ShowmeError, match="unknown sequence"):
        run_bench(small_config(bench_data, sequences=["nope"]), tmp_path / "a", live=False)
    with pytest.raises(ShowmeError, match="unknown stage-1|unknown pose|unknown"):
        run_bench(small_config(bench_data, poses=["colmapp"]), tmp_path / "b", live=False)
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "results.sqlite").write_text("not a database")
    with pytest.raises(ShowmeError, match="results database"):
        run_bench(small_config(bench_data), tmp_path / "c", live=False)


def test_decompose_joins_the_recon_cells_only_when_asked(bench_data):
    seq = str(bench_data / "20230101000000")
    fp = sequence_fingerprint(seq)
    plain = plan_cells(small_config(bench_data), [("20230101000000", seq, fp)])
    asked = plan_cells(small_config(bench_data, decompose=True, decompose_conf={"label_views": 8}),
                       [("20230101000000", seq, fp)])
    assert all("decompose" not in c.settings for c in plain)
    recon = [c for c in asked if c.kind == "recon"]
    assert recon and all(c.settings["decompose"]["label_views"] == 8 for c in recon)
    assert [c.settings_hash for c in plain if c.kind == "poses"] == [c.settings_hash for c in asked if c.kind == "poses"]
    assert {c.settings_hash for c in plain if c.kind == "recon"}.isdisjoint(c.settings_hash for c in recon)

"""``showme bench``: run the grid of a :class:`~showme.bench.grid.BenchConfig`, resumably.

The runner plans the cells, skips those already in the results store with the same settings hash,
submits the others to an executor as soon as the cells they read are done (a ``recon`` cell waits
for its ``poses`` cell), and records each outcome in the store the moment it arrives. A failed
``poses`` cell fails its ``recon`` cells with its error (they count as not reconstructed). Killing
the runner loses at most the cells in flight: they are ``running`` in the store and the next run
redoes them; Ctrl-C stops it the same way, with a message.
"""

from __future__ import annotations

import time
from pathlib import Path

from showme.bench.executors import make_executor, threads_per_worker
from showme.bench.grid import BenchConfig, Cell, plan_cells, sequence_fingerprint
from showme.bench.progress import RunProgress
from showme.bench.store import ResultsStore
from showme.errors import ShowmeError
from showme.log import logger
from showme.outputs import write_json

CONFIG_NAME = "bench.json"


def bench_sequences(config: BenchConfig):
    """The sequences of ``config`` (a dataset root or one sequence folder), filtered by ``config.sequences``."""
    from showme.data.sequence import is_sequence_dir, open_dataset, open_sequence

    root = Path(config.data_dir)
    if not root.exists():
        raise ShowmeError("no such data folder", root, "give a dataset root or a sequence folder in the SHOWMe layout")
    seqs = [open_sequence(root)] if is_sequence_dir(root) else open_dataset(root)
    if config.sequences:
        by_id = {s.seq_id: s for s in seqs}
        unknown = [s for s in config.sequences if s not in by_id]
        if unknown:
            raise ShowmeError(f"unknown sequence(s) {unknown}", root, f"use some of {sorted(by_id)}")
        seqs = [by_id[s] for s in config.sequences]
    return seqs


def run_bench(config: BenchConfig, out: str | Path, executor: str = "local", workers: int | None = None,
              address: str | None = None, retry_failed: bool = False, live: bool | None = None) -> dict:
    """Run (or resume) the benchmark of ``config`` into the run folder ``out``; returns a summary.

    ``retry_failed``: also redo failed cells whose settings have not changed (by default a rerun
    does only what is missing or changed, and a failure stays a failure).
    """
    out = Path(out)
    config.check()
    seqs = bench_sequences(config)
    if not seqs:
        raise ShowmeError("no sequences found", config.data_dir, "point DATA_DIR at a folder of SHOWMe sequences")
    store = ResultsStore(out)
    planned = []
    for seq in seqs:
        fp = sequence_fingerprint(seq.path)
        meta = seq.meta or {}
        store.put_sequence({"seq_id": seq.seq_id, "seq_dir": str(seq.path), "num_frames": len(seq.frame_ids),
                            "object": meta.get("object"), "size_class": meta.get("size_class"),
                            "texture_class": meta.get("texture_class"), "grasp_type": meta.get("grasp_type"),
                            "fingerprint": fp})
        planned.append((seq.seq_id, str(seq.path), fp))
    write_json(out / CONFIG_NAME, config.to_json())
    store.set_run_info("config", config.to_json())
    cells = plan_cells(config, planned)
    return run_cells(cells, store, out, executor=executor, workers=workers, address=address,
                     retry_failed=retry_failed, live=live)


def _current(row: dict | None, cell: Cell, retry_failed: bool) -> bool:
    if row is None or row["settings_hash"] != cell.settings_hash:
        return False
    if row["status"] == "ok":
        return cell.kind != "poses" or Path(row["outputs"].get("poses", "")).is_file()
    return row["status"] == "failed" and not retry_failed


def run_cells(cells: list[Cell], store: ResultsStore, run_dir: str | Path, executor: str = "local",
              workers: int | None = None, address: str | None = None, retry_failed: bool = False,
              live: bool | None = None, cell_fn=None) -> dict:
    """Run the ``cells`` not yet current in ``store`` on ``executor``; returns counts and seconds.

    ``cell_fn`` (default :func:`showme.bench.work.run_cell`) maps a payload to an outcome.
    """
    from showme.bench.work import run_cell

    t0 = time.time()
    run_dir = Path(run_dir)
    rows = {r["cell_id"]: r for r in store.cells()}
    state: dict[str, dict] = {}  # cell_id -> {"status", "outputs", "error"} of cells current or finished now
    todo: list[Cell] = []
    for c in cells:
        if _current(rows.get(c.cell_id), c, retry_failed):
            state[c.cell_id] = rows[c.cell_id]
        else:
            todo.append(c)
    reused = len(cells) - len(todo)
    if not todo:
        logger.info("benchmark: all %d cells are up to date in %s", len(cells), store.path)
        return {"cells": len(cells), "reused": reused, "ran": 0, "failed": 0, "seconds": 0.0,
                "run_dir": str(run_dir)}
    ex = make_executor(executor, cell_fn or run_cell, workers=workers, address=address)
    prog = RunProgress(len(cells), reused, ex.workers, live=live)
    threads = threads_per_worker(ex.workers)
    in_flight: dict = {}  # handle -> cell
    waiting = list(todo)
    ran = failed = 0
    try:
        while waiting or in_flight:
            still = []
            for c in waiting:
                deps = [state.get(d) for d in c.deps]
                if any(d is None for d in deps):
                    still.append(c)
                    continue
                bad = [(dep_id, d) for dep_id, d in zip(c.deps, deps) if d["status"] != "ok"]
                if bad:
                    dep_id, d = bad[0]
                    outcome = _dependency_failed(c, dep_id, d)
                    store.finish(c, outcome)
                    state[c.cell_id] = outcome
                    failed += 1
                    prog.skipped(c.cell_id, outcome["error"])
                    continue
                payload = {**c.to_json(), "run_dir": str(run_dir), "output": str(c.output(run_dir)),
                           "threads": threads}
                if c.deps:
                    payload["poses_output"] = state[c.deps[0]]["outputs"].get("poses")
                store.mark_running(c)
                in_flight[ex.submit(payload)] = c
                prog.started()
            waiting = still
            if not in_flight:
                if waiting:  # pragma: no cover - a dependency outside the plan
                    raise ShowmeError(f"cells wait for cells that are not planned: {[c.cell_id for c in waiting]}")
                break
            for h in ex.wait(list(in_flight), timeout=1.0):
                c = in_flight.pop(h)
                try:
                    outcome = ex.result(h)
                except Exception as e:  # noqa: BLE001 - a worker that died (out of memory, killed)
                    outcome = {"status": "failed", "error": f"worker failed: {type(e).__name__}: {e}",
                               "metrics": {}, "outputs": {}}
                store.finish(c, outcome)
                state[c.cell_id] = outcome
                ran += 1
                failed += outcome["status"] != "ok"
                prog.finished(c.cell_id, outcome)
    except KeyboardInterrupt:
        logger.warning("interrupted: %d cell(s) in flight are not recorded; rerun the same command to resume",
                       len(in_flight))
        raise
    finally:
        prog.close()
        ex.close()
    return {"cells": len(cells), "reused": reused, "ran": ran, "failed": failed,
            "seconds": round(time.time() - t0, 2), "run_dir": str(run_dir)}


def _dependency_failed(cell: Cell, dep_id: str, dep: dict) -> dict:
    from showme.evaluate.recon import ReconEvalConfig, failed_result

    error = f"{dep_id} failed: {dep.get('error')}"
    metrics = failed_result(error, ReconEvalConfig()) if cell.kind == "recon" else {}
    return {"status": "failed", "error": error, "metrics": metrics, "outputs": {}, "wall_s": 0.0,
            "peak_mem_mb": None, "started_at": time.time()}

"""The results store of a benchmark run: one SQLite database in the run folder.

One row per cell (a sequence and its methods), written in a transaction when the
cell starts (``running``) and when it ends (``ok`` or ``failed``). SQLite's
journal makes every write all-or-nothing, so killing the runner at any moment
(even ``kill -9``) leaves the rows of finished cells intact and at worst some
``running`` rows, which the next run redoes.

Schema (``cells``): ``cell_id`` (primary key), ``kind`` (``poses`` | ``recon``),
``sequence``, ``poses_method``, ``recon_method``, ``settings_hash``, ``status``,
``error``, the headline metrics as columns (``rot_err_deg``, ``trans_err_m``,
``detection_rate``, ``fscore_5mm``, ``fscore_2mm``, ``acc_cm``, ``comp_cm``),
every metric as JSON (``metrics``), the cell's outputs as JSON (``outputs``),
``wall_s``, ``peak_mem_mb``, ``started_at``, ``finished_at`` (UNIX seconds).
``sequences`` holds what the breakdowns need (size and texture class, object).
"""

from __future__ import annotations

import json
import sqlite3
import time
from contextlib import closing
from pathlib import Path

from showme.errors import ShowmeError

DB_NAME = "results.sqlite"
METRIC_COLUMNS = ("rot_err_deg", "trans_err_m", "detection_rate", "fscore_5mm", "fscore_2mm", "acc_cm", "comp_cm")

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS cells (
    cell_id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    sequence TEXT NOT NULL,
    poses_method TEXT NOT NULL,
    recon_method TEXT,
    settings_hash TEXT NOT NULL,
    status TEXT NOT NULL,
    error TEXT,
    {", ".join(c + " REAL" for c in METRIC_COLUMNS)},
    metrics TEXT,
    outputs TEXT,
    wall_s REAL,
    peak_mem_mb REAL,
    started_at REAL,
    finished_at REAL
);
CREATE TABLE IF NOT EXISTS sequences (
    seq_id TEXT PRIMARY KEY,
    seq_dir TEXT NOT NULL,
    num_frames INTEGER,
    object TEXT,
    size_class TEXT,
    texture_class TEXT,
    grasp_type TEXT,
    fingerprint TEXT
);
CREATE TABLE IF NOT EXISTS run (key TEXT PRIMARY KEY, value TEXT);
"""


class ResultsStore:
    """The ``results.sqlite`` of a run folder; every method is one transaction."""

    def __init__(self, run_dir: str | Path):
        self.path = Path(run_dir) / DB_NAME
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            with closing(self._connect()) as con, con:
                con.executescript(_SCHEMA)
        except sqlite3.DatabaseError as e:
            raise ShowmeError(f"not a readable results database ({e})", self.path,
                              "move it away (or choose another --out) and rerun") from None

    def _connect(self) -> sqlite3.Connection:
        con = sqlite3.connect(self.path, timeout=60)
        con.row_factory = sqlite3.Row
        return con

    # writes -----------------------------------------------------------------------------------------
    def put_sequence(self, info: dict) -> None:
        cols = ("seq_id", "seq_dir", "num_frames", "object", "size_class", "texture_class", "grasp_type",
                "fingerprint")
        with closing(self._connect()) as con, con:
            con.execute(f"INSERT OR REPLACE INTO sequences ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})",
                        [info.get(c) for c in cols])

    def set_run_info(self, key: str, value) -> None:
        with closing(self._connect()) as con, con:
            con.execute("INSERT OR REPLACE INTO run (key, value) VALUES (?, ?)", (key, json.dumps(value, default=str)))

    def mark_running(self, cell) -> None:
        """Record that ``cell`` (a :class:`~showme.bench.cells.Cell`) has started, replacing any older row."""
        with closing(self._connect()) as con, con:
            con.execute("INSERT OR REPLACE INTO cells (cell_id, kind, sequence, poses_method, recon_method, "
                        "settings_hash, status, started_at) VALUES (?, ?, ?, ?, ?, ?, 'running', ?)",
                        (cell.cell_id, cell.kind, cell.sequence, cell.poses_method, cell.recon_method,
                         cell.settings_hash, time.time()))

    def finish(self, cell, outcome: dict) -> None:
        """Record a finished cell: ``outcome`` has ``status``, ``error``, ``metrics``, ``outputs``, ``wall_s``, ``peak_mem_mb``."""
        metrics = outcome.get("metrics") or {}
        values = [metrics.get(c) if isinstance(metrics.get(c), (int, float)) else None for c in METRIC_COLUMNS]
        with closing(self._connect()) as con, con:
            con.execute(
                "INSERT OR REPLACE INTO cells (cell_id, kind, sequence, poses_method, recon_method, settings_hash, "
                f"status, error, {', '.join(METRIC_COLUMNS)}, metrics, outputs, wall_s, peak_mem_mb, started_at, "
                f"finished_at) VALUES ({', '.join('?' * (14 + len(METRIC_COLUMNS)))})",
                [cell.cell_id, cell.kind, cell.sequence, cell.poses_method, cell.recon_method, cell.settings_hash,
                 outcome["status"], outcome.get("error"), *values,
                 json.dumps(metrics, default=float), json.dumps(outcome.get("outputs") or {}, default=str),
                 outcome.get("wall_s"), outcome.get("peak_mem_mb"), outcome.get("started_at"), time.time()])

    # reads ------------------------------------------------------------------------------------------
    def cell(self, cell_id: str) -> dict | None:
        with closing(self._connect()) as con:
            row = con.execute("SELECT * FROM cells WHERE cell_id = ?", (cell_id,)).fetchone()
        return None if row is None else _row(row)

    def cells(self, kind: str | None = None, status: str | None = None) -> list[dict]:
        """Every cell row (metrics and outputs decoded), ordered by kind, sequence and methods."""
        q, args = "SELECT * FROM cells", []
        where = []
        if kind is not None:
            where.append("kind = ?")
            args.append(kind)
        if status is not None:
            where.append("status = ?")
            args.append(status)
        if where:
            q += " WHERE " + " AND ".join(where)
        q += " ORDER BY kind, sequence, poses_method, recon_method"
        with closing(self._connect()) as con:
            return [_row(r) for r in con.execute(q, args).fetchall()]

    def sequences(self) -> dict[str, dict]:
        with closing(self._connect()) as con:
            return {r["seq_id"]: dict(r) for r in con.execute("SELECT * FROM sequences ORDER BY seq_id").fetchall()}

    def run_info(self) -> dict:
        with closing(self._connect()) as con:
            return {r["key"]: json.loads(r["value"]) for r in con.execute("SELECT key, value FROM run").fetchall()}


def _row(row: sqlite3.Row) -> dict:
    d = dict(row)
    for k in ("metrics", "outputs"):
        d[k] = json.loads(d[k]) if d.get(k) else {}
    return d


def open_store(run_dir: str | Path) -> ResultsStore:
    """The store of an existing run folder (for reports); a clear error when there is none."""
    path = Path(run_dir) / DB_NAME
    if not path.is_file():
        raise ShowmeError("no results database here", path, "run `showme bench DATA_DIR --out RUN_DIR` first")
    return ResultsStore(run_dir)

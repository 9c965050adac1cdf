"""`showme report`: every table in every format with known values, the figures, and the HTML page
rendered by a real headless browser (chromium, installed by the test setup)."""

from __future__ import annotations

import csv
import io
import re

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from showme.bench.runner import run_bench
from showme.bench.store import ResultsStore
from showme.cli import app
from showme.errors import ShowmeError
from showme.report.build import write_report
from showme.report.formats import latex_escape
from showme.report.tables import all_tables

from .conftest import BAD_SEQ, small_config

TABLE_KEYS = {"table2", "table3", "relative_pose", "rigid_large", "recon_large", "rigid_textured",
              "recon_textured", "per_sequence", "failures"}


@pytest.fixture(scope="module")
def run_dir(bench_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("report_run")
    run_bench(small_config(bench_data), out, executor="inline", live=False)
    return out


def test_tables_have_the_papers_averages(run_dir):
    store = ResultsStore(run_dir)
    cells = store.cells()
    tables = {t.key: t for t in all_tables(cells, store.sequences())}
    assert set(tables) == TABLE_KEYS
    t3 = tables["table3"]
    row = {(r[0], r[1]): dict(zip(t3.columns, r)) for r in t3.rows}
    gt = row[("gt", "vh")]
    f = {c["sequence"]: c["fscore_5mm"] for c in cells if c["cell_id"].startswith("recon/") and c["poses_method"] == "gt"}
    # the failed sequence counts as F = 0 in the mean, and as not reconstructed in the rate
    assert gt["Rec. rate (%)"] == pytest.approx(200 / 3)
    assert gt["F@5mm (%)"] == pytest.approx(sum(f.values()) / 3) and f[BAD_SEQ] == 0.0
    acc = [c["acc_cm"] for c in cells if c["kind"] == "recon" and c["status"] == "ok"]
    assert gt["Acc.† (cm)"] == pytest.approx(np.mean(acc))
    assert row[("hand-fixed", "vh")]["Rec. rate (%)"] == 0.0
    t2 = {r[0]: dict(zip(tables["table2"].columns, r)) for r in tables["table2"].rows}
    assert t2["gt"]["Rot. err. (°)"] == pytest.approx(0.0, abs=1e-6) and t2["gt"]["Detection (%)"] == 100.0
    assert t2["hand-fixed"]["Detection (%)"] == 0.0
    assert len(tables["failures"].rows) == 4  # three hand-fixed reconstructions and the empty-mask one
    assert tables["per_sequence"].rows[0][0] == "20230101000000"


def test_every_format_and_figure_is_written(run_dir):
    written = write_report(run_dir, "md,latex,csv,html")
    md = written["md"].read_text()
    assert "### Table 2: hand pose and rigid transforms" in md and "### Table 3: reconstruction" in md
    tex = written["latex"].read_text()
    assert tex.count(r"\begin{tabular}") == len(TABLE_KEYS) and r"Acc.$^\dagger$" in tex
    for key in TABLE_KEYS:
        rows = list(csv.reader(io.StringIO((written["csv"] / f"{key}.csv").read_text())))
        assert rows and len(set(map(len, rows))) == 1
    page = written["html"].read_text()
    for key in TABLE_KEYS:
        assert f'id="{key}"' in page
    srcs = re.findall(r"<img src='([^']+)'", page)
    # two summary figures, and per sequence its camera paths and the overlays of its meshes
    assert len(srcs) == 2 + 3 + 2
    for src in srcs:
        img = np.asarray(Image.open(written["html"].parent / src).convert("L"), dtype=float)
        assert img.std() > 5, src


def test_latex_escapes_the_table_symbols():
    assert latex_escape("F@5mm (%)") == r"F@5mm (\%)"
    assert latex_escape("Acc.† ± 1°_x") == r"Acc.$^\dagger$ $\pm$ 1$^\circ$\_x"


def test_html_report_renders_in_a_headless_browser(run_dir, tmp_path):
    from showme.report.browser import find_browser, loaded_dom, screenshot

    if find_browser() is None:
        pytest.skip("no chromium here (scripts/setup.sh test installs it)")
    page = write_report(run_dir, "html")["html"]
    dom = loaded_dom(page)
    loaded, total = map(int, re.search(r'data-images-ok="(\d+)/(\d+)"', dom).groups())
    assert total == 7 and loaded == total
    assert dom.count("<table") == len(TABLE_KEYS)
    png = np.asarray(Image.open(screenshot(page, tmp_path / "shot.png", height=1600)).convert("L"), dtype=float)
    assert png.shape == (1600, 1400)
    assert png.std() > 20 and (png < 128).mean() > 0.01  # text, tables and plots, not a blank page


def test_report_cli_and_errors(run_dir, tmp_path):
    r = CliRunner().invoke(app, ["report", str(run_dir), "--format", "csv"])
    assert r.exit_code == 0 and "csv:" in r.output
    r = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert r.exit_code == 2 and "results.sqlite" in r.output and "showme bench" in r.output
    with pytest.raises(ShowmeError, match="unknown report format"):
        write_report(run_dir, "pdf")


def test_decompose_table_averages_the_scores_and_counts_failures():
    from showme.report.tables import table_decompose

    def cell(seq, dec):
        return {"kind": "recon", "poses_method": "gt", "recon_method": "sdf", "sequence": seq, "status": "ok",
                "metrics": {"fscore_5mm": 90.0, "decompose": dec}}

    def scores(obj, fused, iou, hand, kp, mpjpe, tp, fp, fn):
        return {"object": {"fscore_5mm": obj}, "fused_as_object": {"fscore_5mm": fused}, "labels": {"object_iou": iou},
                "hand": {"mean_vertex_error_mm": hand, "keypoints_only_vertex_error_mm": kp, "mpjpe_mm": mpjpe},
                "contacts": {"tp": tp, "fp": fp, "fn": fn}, "seconds": 60.0}

    cells = [cell("a", scores(90, 60, 0.8, 4, 6, 5, 4, 0, 0)), cell("b", scores(70, 50, 0.6, 8, 10, 7, 2, 1, 1)),
             cell("c", {"error": "no hand"}), {**cell("d", None), "metrics": {"fscore_5mm": 80.0}}]
    t = table_decompose(cells)
    assert t.rows == [["gt", "sdf", 80.0, 55.0, 0.7, 6.0, 8.0, 6.0, "86 / 86", 1, 60.0, 3]]
    assert table_decompose([{**cell("d", None), "metrics": {}}]) is None

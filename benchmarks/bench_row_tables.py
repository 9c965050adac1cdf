"""The optimiser of `sdf`'s row tables: the distinct rows found with a word scan (`flagged_rows`, the
default) against a plain `nonzero` over the table-long flags, in the same process, alternating.

Runs `sdf` from GT poses (no pose refinement, one stage of ITERATIONS at the default lattice) on one
sequence with each variant REPEATS times, and prints the profile's optimiser seconds per iteration of
each (`showme.recon.profile`) and their ratio. The meshes are the same either way (the same rows in the
same order; `tests/recon/test_row_tables.py`).

Run: .venv/bin/python benchmarks/bench_row_tables.py [SEQ_DIR] [--iterations 150] [--repeats 2] [--threads 1]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sequence", nargs="?", default="bench_data/synth_bench/20230101000000")
    ap.add_argument("--iterations", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    os.environ["SHOWME_PROFILE"] = "1"
    import torch

    from showme.data import open_sequence
    from showme.recon import row_tables
    from showme.recon.run import reconstruct

    torch.set_num_threads(args.threads)
    seq = open_sequence(args.sequence)
    word_scan = row_tables.flagged_rows
    variants = {"nonzero": lambda flags: flags.nonzero().squeeze(1), "word scan": word_scan}
    conf = {"pose_pass_iterations": 0, "refine_poses": False, "stages": [[192, args.iterations, 0.0]]}
    per_it: dict[str, list[float]] = {k: [] for k in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for name, fn in variants.items():
                row_tables.flagged_rows = fn
                t0 = time.time()
                res, _ = reconstruct(seq, "gt", "sdf", out=f"{tmp}/{rep}_{name.replace(' ', '_')}/mesh.ply",
                                     conf=conf, force=True)
                opt_s = res.info["profile_s"]["optimiser"]
                per_it[name].append(opt_s / args.iterations)
                print(f"  {name:10s} run {rep + 1}: optimiser {opt_s:.1f} s ({1000 * opt_s / args.iterations:.1f} ms "
                      f"an iteration), {time.time() - t0:.0f} s in all", flush=True)
    row_tables.flagged_rows = word_scan
    a, b = (sum(per_it[k]) / len(per_it[k]) for k in ("nonzero", "word scan"))
    print(f"{seq.seq_id}, {args.iterations} iterations, {args.threads} thread(s): optimiser {1000 * a:.1f} -> "
          f"{1000 * b:.1f} ms an iteration (word scan / nonzero = {b / a:.2f})")


if __name__ == "__main__":
    main()

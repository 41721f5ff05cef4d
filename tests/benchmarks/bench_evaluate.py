"""Benchmark (not collected by pytest): accuracy and repeatability of a batch of 6 simulated
recordings of the 120 mm square (~1,000 points each). Target: the batch in < 2 s.

Run: /work/venv/bin/python tests/benchmarks/bench_evaluate.py [repeats]
"""

from __future__ import annotations

import statistics
import sys
import time

from snakecli.core.evaluation import compare_trials, evaluate_accuracy
from snakecli.core.evaluation.synthetic import square_reference
from snakecli.core.tracker_sim import RobotErrorModel, simulate_tracker


def main(repeats: int = 5) -> None:
    ref = square_reference(start=(0.0, 0.0, 1235.0), z_mm=1180.0)
    recs = [simulate_tracker(ref.t, ref.position, seed=s, frame_seed=0, errors=RobotErrorModel(scatter_mm=0.5, bias_mm=1.0))
            for s in range(6)]
    print(f"batch: {len(recs)} recordings, {[r.t.size for r in recs]} points")
    acc, rep = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for r in recs:
            evaluate_accuracy(r.t, r.position, ref)
        acc.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for a, b in ((recs[1], recs[0]), (recs[3], recs[2]), (recs[5], recs[4])):
            compare_trials(a.t, a.position, b.t, b.position)
        rep.append(time.perf_counter() - t0)
    print(f"accuracy of 6 recordings (registration incl. 8 symmetry copies): median {statistics.median(acc):.3f} s "
          f"(min {min(acc):.3f}, max {max(acc):.3f}) over {repeats} runs; target < 2 s")
    print(f"repeatability of 3 pairs (time matching, shift estimated): median {statistics.median(rep):.3f} s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)

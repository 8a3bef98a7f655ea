"""H-EM-GMM's time over IH-GMM's end to end, per TUM frame, in CPU time and wall time.

    python benchmarks/bench_hem_ratio.py [--repeats 5] [--frames 30]

``run_benchmarks.py`` reports this ratio in wall time, which moves with the load
of a shared machine: H-EM-GMM runs 0.1 s or more a frame and is preempted by
whatever else runs, while IH-GMM's best of five finds a quiet moment. This
script times both in the CPU time of this thread as well (``time.thread_time``:
time the thread ran, not time it waited), per frame the best of ``--repeats``
calls of IH-GMM (``IHGaussianMixture().fit(transformer.transform(depth))``)
and of 2 calls of H-EM-GMM (``baselines.hierarchical_em`` of the frame's
filtered points, as in ``run_benchmarks.py``), interleaved, and prints the
medians over frames of the per-frame ratios, with the load average.
"""

from _common import TUM, cpu_model, shared_data, tum_depths  # noqa: I001  (first: one thread)

import argparse  # noqa: E402
import os  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm.depth import DepthMapTransformer  # noqa: E402

import baselines  # noqa: E402


def best(fn, repeats):
    """(best thread CPU time, best wall time) of ``repeats`` calls, in ms."""
    cpu = wall = float("inf")
    for _ in range(repeats):
        c, w = time.thread_time(), time.perf_counter()
        fn()
        cpu = min(cpu, time.thread_time() - c)
        wall = min(wall, time.perf_counter() - w)
    return 1e3 * cpu, 1e3 * wall


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--frames", type=int, default=30)
    args = parser.parse_args()
    data = shared_data()
    if data is None:
        print("no shared data: nothing to measure")
        return
    depths = tum_depths(data)[: args.frames]
    transformer = DepthMapTransformer(**TUM).fit(depths[0])
    IHGaussianMixture().fit(transformer.transform(depths[0]))  # warm-up
    baselines.hierarchical_em(transformer.transform(depths[0]))
    print(f"{cpu_model()}; load average at the start {os.getloadavg()}")
    ours, theirs = [], []
    for depth in depths:
        X = transformer.transform(depth)
        ours.append(
            best(lambda: IHGaussianMixture().fit(transformer.transform(depth)), args.repeats)
        )
        theirs.append(best(lambda: baselines.hierarchical_em(X), 2))
    ours, theirs = np.array(ours), np.array(theirs)
    for j, clock in enumerate(("thread CPU time", "wall time")):
        print(
            f"{clock:>16}: IH-GMM end to end {np.median(ours[:, j]):7.3f} ms, H-EM-GMM "
            f"{np.median(theirs[:, j]):8.1f} ms, ratio per frame, median "
            f"{np.median(theirs[:, j] / ours[:, j]):6.1f}x"
        )
    print(f"{len(depths)} TUM frames; load average at the end {os.getloadavg()}")


if __name__ == "__main__":
    main()

"""Cold start: the first ``python -m sklearn_ihgmm demo`` on an empty numba cache vs warm.

Each row runs the demo in a fresh process with ``NUMBA_CACHE_DIR`` pointed at
a new empty folder (cold: every kernel compiles), then again with the same
folder (warm: every kernel loads from the cache). With ``--before REF`` the
same rows run first for a copy of the package at git ``REF`` (``git archive``
into a temporary folder; repeat the option for more), so that before and after
are measured in one run on one machine; ratios are to the first. ``--by-module``
adds one more cold process per tree that records
numba's ``numba:compile`` events and prints the compile time by kernel module
(exclusive: a kernel compiled while compiling its caller counts for its own
module only).

::

    python benchmarks/bench_cold_start.py                      # this tree
    python benchmarks/bench_cold_start.py --before main --by-module --json out.json
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO = ["-m", "sklearn_ihgmm", "demo", "--picture", ""]

# Run inside the child: the demo with a recorder of numba's compile events.
_BY_MODULE = r"""
import json, sys, time
from numba.core import event as ev

stack, spent, count, per_kernel = [], {}, {}, []

class Listener(ev.Listener):
    def on_start(self, event):
        stack.append([time.perf_counter(), 0.0])
    def on_end(self, event):
        start, inner = stack.pop()
        total = time.perf_counter() - start
        disp = event.data["dispatcher"]
        module = getattr(disp.py_func, "__module__", "?")
        spent[module] = spent.get(module, 0.0) + total - inner
        per_kernel.append([module + "." + disp.py_func.__name__,
                           str(event.data["args"]), total - inner])
        count[module] = count.get(module, 0) + 1
        if stack:
            stack[-1][1] += total

ev.register("numba:compile", Listener())
from sklearn_ihgmm.cli import main
import contextlib, io
with contextlib.redirect_stdout(io.StringIO()):
    main(sys.argv[1:])
print(json.dumps({"modules": {m: [spent[m], count[m]] for m in spent},
                  "kernels": per_kernel}))
"""


def tree_at(ref, into):
    """The package as committed at git ``ref``, extracted below ``into``."""
    blob = subprocess.run(
        ["git", "-C", str(ROOT), "archive", ref, "sklearn_ihgmm"], check=True, capture_output=True
    ).stdout
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(into, filter="data")
    return Path(into)


def run(tree, cache, args, code=None):
    env = dict(
        os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1"
    )
    cmd = [sys.executable] + (["-c", code] + args[2:] if code else args)
    with tempfile.TemporaryDirectory() as cwd:
        start = time.perf_counter()
        out = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
        seconds = time.perf_counter() - start
    if out.returncode:
        raise RuntimeError(f"{cmd} failed:\n{out.stderr}")
    return seconds, out


def measure(label, tree, by_module):
    with tempfile.TemporaryDirectory() as cache:
        cold, _ = run(tree, cache, DEMO)
        warm, _ = run(tree, cache, DEMO)
    row = {"tree": label, "cold_s": cold, "warm_s": warm}
    print(
        f"{label:<12} cold {cold:7.1f} s   warm {warm:6.1f} s   cold/warm {cold / warm:5.1f}",
        file=sys.stderr,
        flush=True,
    )
    if by_module:
        with tempfile.TemporaryDirectory() as cache:
            _, out = run(tree, cache, DEMO, code=_BY_MODULE)
        record = json.loads(out.stdout.strip().splitlines()[-1])
        row["compile_by_module"] = record["modules"]
        row["compile_by_kernel"] = record["kernels"]
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--before",
        metavar="REF",
        action="append",
        default=[],
        help="also measure the package at git REF (repeatable; the first is the baseline)",
    )
    parser.add_argument(
        "--by-module",
        action="store_true",
        help="compile time by kernel module (one more cold run per tree)",
    )
    parser.add_argument("--json", metavar="PATH", help="write the rows as JSON")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for ref in args.before:
            into = Path(tmp) / ref.replace("/", "_")
            rows.append(measure(f"at {ref}", tree_at(ref, into), args.by_module))
        rows.append(measure("this tree", ROOT, args.by_module))
    cpu = next(
        (
            line.split(":", 1)[1].strip()
            for line in subprocess.run(
                ["lscpu"], capture_output=True, text=True
            ).stdout.splitlines()
            if line.startswith("Model name")
        ),
        platform.processor(),
    )
    print(
        f"\nfirst `python -m sklearn_ihgmm demo`, fresh process; CPU {cpu}, {os.cpu_count()} cores"
    )
    print(f"{'tree':<16} {'cold s':>8} {'warm s':>8} {'cold/warm':>10}")
    for row in rows:
        print(
            f"{row['tree']:<16} {row['cold_s']:>8.1f} {row['warm_s']:>8.1f} "
            f"{row['cold_s'] / row['warm_s']:>10.1f}"
        )
    for row in rows[1:]:
        print(
            f"cold start {row['tree']} / {rows[0]['tree']}: {row['cold_s'] / rows[0]['cold_s']:.2f}"
        )
    for row in rows:
        if "compile_by_module" in row:
            print(f"\ncompile time by module, {row['tree']} (s, kernels compiled)")
            items = sorted(row["compile_by_module"].items(), key=lambda kv: -kv[1][0])
            for module, (seconds, n) in items:
                print(f"  {module:<36} {seconds:7.1f} {n:5d}")
            print(f"  {'total':<36} {sum(s for s, _ in row['compile_by_module'].values()):7.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"cpu": cpu, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()

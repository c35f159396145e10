"""The workloads `cargo bench --bench core` times, described once for the peer scripts.

Every workload uses the shapes and settings of the crate's own bench of the same name
(benches/core.rs), so the figures can be set side by side:

  fqe_step      W1: residual Q-net 14 -> 50 -> 2 blocks of 50 -> 1, batch 32, target from a
                frozen copy (y = r + 0.99 Q'(s', a')), MSE on Q(s, a), Adam lr 1e-3
                (ssw: peer_w1_fqe_step_14_1)
  mbe_step      W2: 14 -> 200 -> 200 -> 200 -> 5, batch 32, MSE, Adam lr 5e-4
                (ssw: peer_w2_mbe_step_14_5)
  mbe_forward   W3: the W2 net on 2500 rows (ssw: peer_w3_forward_2500_14_5)
  dqn_step      W4: 5 -> 50 -> 50 -> 9, batch 32, y = r + 0.99 max_a Q'(s', a), Huber
                (delta 1) on Q(s, a), Adam lr 1e-3 (ssw: dqn_step_5_9)

Timing: each step function is run WARMUP times, then REPEATS blocks of enough steps to
last at least BLOCK_SECONDS each; the figure is the median over blocks of the time per
step, in microseconds. Batches cycle through a pool of POOL pre-drawn ones, as in the
Rust bench. Results go to standard output as one JSON object per line.
"""

import json
import statistics
import sys
import time

POOL = 64
BATCH = 32
GAMMA = 0.99
WARMUP = 200
REPEATS = 7
BLOCK_SECONDS = 0.3

# name: (inputs, hidden layout, outputs). "res" layouts are Linear(in, w), ReLU, blocks
# residual blocks of width w, Linear(w, out); "mlp" layouts list hidden widths.
NETS = {
    "fqe_step": ("res", 14, (50, 2), 1),
    "mbe_step": ("mlp", 14, (200, 200, 200), 5),
    "mbe_forward": ("mlp", 14, (200, 200, 200), 5),
    "dqn_step": ("mlp", 5, (50, 50), 9),
}
FORWARD_ROWS = 2500


def time_per_step(step, n_items=POOL):
    """Median microseconds per call of `step(i)` (i cycles over the pool)."""
    for i in range(WARMUP):
        step(i % n_items)
    # Size a block to last at least BLOCK_SECONDS.
    n = 10
    while True:
        t0 = time.perf_counter()
        for i in range(n):
            step(i % n_items)
        if time.perf_counter() - t0 >= BLOCK_SECONDS:
            break
        n *= 2
    per_step = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for i in range(n):
            step(i % n_items)
        per_step.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(per_step)


def report(peer, version, dtype, workload, us, note=""):
    line = {
        "peer": peer,
        "version": version,
        "dtype": dtype,
        "workload": workload,
        "us_per_step": round(us, 2),
    }
    if note:
        line["note"] = note
    print(json.dumps(line))
    sys.stdout.flush()


def parse_args(argv):
    """`--dtype f32|f64` (default f64) and `--only NAME` (repeatable)."""
    dtype, only = "f64", []
    it = iter(argv)
    for a in it:
        if a == "--dtype":
            dtype = next(it)
        elif a == "--only":
            only.append(next(it))
        else:
            raise SystemExit(f"unknown argument {a!r} (use --dtype f32|f64, --only NAME)")
    if dtype not in ("f32", "f64"):
        raise SystemExit("--dtype must be f32 or f64")
    unknown = [o for o in only if o not in NETS]
    if unknown:
        raise SystemExit(f"unknown workload(s) {unknown}; known: {list(NETS)}")
    return dtype, only or list(NETS)

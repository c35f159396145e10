#!/usr/bin/env python3
"""What a Python callable costs against the in-process network: the README's Mountain Car
example (3 members, FQE 10,000 and model 5,000 steps) evaluated through `ssw.evaluate`
with the policy fixtures/policies/mountaincar/e1.json given three ways, alternated over
REPEATS rounds in one sitting:

- `network`: the file, evaluated in process by the library;
- `callable`: the same network as a NumPy function of a batch of states;
- `program`: `scripts/policy_server.py --numpy` behind the JSON-lines protocol.

    pip install ./python && python3 scripts/python_callable_cost.py [REPEATS]

It prints each way's wall times, their medians and the ratio to the network's, and checks
that the three give the same values. Run it with OPENBLAS_NUM_THREADS=1 (or MKL's or
OpenMP's): ssw's own threads already use every core, and NumPy's BLAS threads on a tiny
product only contend with them.
"""

import statistics
import sys
import time
from pathlib import Path

import numpy as np

import ssw

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import policy_server  # noqa: E402

NETWORK = ROOT / "fixtures/policies/mountaincar/e1.json"
LOG = ROOT / "fixtures/evaluate/mountaincar-b1-log.csv"
SPEC = ROOT / "fixtures/evaluate/mountaincar-spec.json"
BUDGET = dict(members=3, fqe_steps=10000, mbe_steps=5000, progress=False)


def numpy_policy(path):
    """The network of `path` as a NumPy function: greedy actions of a batch of states."""
    layers, lo, hi, _ = policy_server.load(path)
    lo, hi = np.array(lo), np.array(hi)
    mats = [None if l[0] == "relu" else (np.array(l[1]).T.copy(), np.array(l[2]))
            for l in layers]

    def act(states):
        x = 2.0 * (states - lo) / (hi - lo) - 1.0
        for m in mats:
            x = np.maximum(x, 0.0) if m is None else x @ m[0] + m[1]
        return x.argmax(axis=1)

    return act


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    ways = {
        "network": str(NETWORK),
        "callable": numpy_policy(NETWORK),
        "program": {"command": f"{sys.executable} {ROOT / 'scripts/policy_server.py'} --numpy {NETWORK}"},
    }
    times = {w: [] for w in ways}
    values = {}
    for _ in range(repeats):
        for way, policy in ways.items():
            start = time.perf_counter()
            r = ssw.evaluate(str(LOG), str(SPEC), {way: policy}, **BUDGET)
            times[way].append(time.perf_counter() - start)
            values[way] = r.values[way]
    base = statistics.median(times["network"])
    for way, t in times.items():
        m = statistics.median(t)
        print(f"{way:9} median {m:6.2f} s ({m / base:.2f}x)  runs: "
              + ", ".join(f"{x:.2f}" for x in t))
    same = all(v == values["network"] for v in values.values())
    print("values identical across the three:", same)
    if not same:
        for way, v in values.items():
            print(way, v)


if __name__ == "__main__":
    main()

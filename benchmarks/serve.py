#!/usr/bin/env python3
"""Serves one of the benchmark's controllers (controllers.py) to `ssw evaluate
--policy-command`, standard library only:

    python3 benchmarks/serve.py reacher_pd kp=10 kd=0.05

Each request line holds `states`; the answer is one action vector per state. The
controllers are deterministic, so ssw's per-state seeds are ignored.
"""

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from controllers import CONTROLLERS, act  # noqa: E402


def main():
    if len(sys.argv) < 2 or sys.argv[1] not in CONTROLLERS:
        sys.exit(f"usage: serve.py CONTROLLER [k=v ...]; controllers: {', '.join(CONTROLLERS)}")
    name = sys.argv[1]
    params = {k: float(v) for k, v in (a.split("=", 1) for a in sys.argv[2:])}
    for line in sys.stdin:
        states = json.loads(line)["states"]
        sys.stdout.write(json.dumps({"actions": [act(name, params, s) for s in states]}) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()

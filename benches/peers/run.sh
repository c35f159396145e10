#!/usr/bin/env bash
# The crate's core benches, then PyTorch and JAX on the same workloads, one after the other
# in one sitting, each on one core (taskset -c 0). Prints one JSON line per figure:
#   benches/peers/run.sh                 # f64 and f32, the crate and its peers
#   PYTHON=/path/to/venv/bin/python benches/peers/run.sh
# Set-up: python3 -m venv /tmp/peers && /tmp/peers/bin/pip install -r benches/peers/requirements.txt
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PYTHON:-python3}
taskset -c 0 cargo bench --bench core -- --noplot >&2
"$PY" - <<'PYEOF'
import json, pathlib
names = {
    "peer_w1_fqe_step_14_1": "fqe_step",
    "peer_w2_mbe_step_14_5": "mbe_step",
    "peer_w3_forward_2500_14_5": "mbe_forward",
    "dqn_step_5_9": "dqn_step",
    "fqe_step_d5_a9": "fqe_step_d5_a9",
    "mbe_step_14_4": "mbe_step_14_4",
    "mbe_forward_2500": "mbe_forward_2500_14_4",
    "mbe_forward_1": "mbe_forward_1_14_4",
}
for bench, workload in names.items():
    for dtype, suffix in (("f64", ""), ("f32", "_f32")):
        est = pathlib.Path("target/criterion") / (bench + suffix) / "new" / "estimates.json"
        median_ns = json.loads(est.read_text())["median"]["point_estimate"]
        print(json.dumps({"peer": "ssw", "dtype": dtype, "workload": workload,
                          "us_per_step": round(median_ns / 1000, 2)}))
PYEOF
cd benches/peers
for dtype in f64 f32; do
  taskset -c 0 "$PY" torch_steps.py --dtype "$dtype"
  taskset -c 0 "$PY" jax_steps.py --dtype "$dtype"
  taskset -c 0 "$PY" jax_steps.py --dtype "$dtype" --scan
done

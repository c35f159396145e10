#!/usr/bin/env python3
"""A policy served to `ssw evaluate --policy-command`, in plain Python (standard library
only): reads an ssw network policy JSON (a fixture as in fixtures/policies/, or its bare
`policy` object) and answers each batch of states with the network's greedy actions (or,
for a policy with `epsilon` > 0, each state's epsilon-greedy probabilities).

    ssw evaluate --policy-command "python3 scripts/policy_server.py fixtures/policies/mountaincar/e1.json" ...

The framing (one JSON line each way per batch) is the README's: ssw writes
`{"batch": N, "states": [[...], ...]}` and this program answers `{"actions": [...]}`.
It is also a template: replace `act` with a call into your own model (a PyTorch module,
a JAX function) and keep the loop.

It answers the probability request too (`"request": "log_probs"` with the logged
`"actions"`, for importance sampling): `{"log_probs": [...]}`, each `ln pi(a | s)`, `null`
for an action the policy never takes. --no-log-probs answers it as an ordinary batch
instead, as a program written before the request does.

--numpy computes each batch as matrix products in NumPy (needs `pip install numpy`; the
sums run in another order, so a near-tie may pick another action): the cost of serving a
policy from an array library, which is what a PyTorch or JAX server pays.

Options for testing how ssw handles a misbehaving policy: --probabilities (answer one-hot
probability rows instead of actions), --crash-after N (exit after N answers),
--wrong-count, --bad-action, --hang (never answer), --garbage (answer a line that is not
JSON).
"""

import json
import math
import operator
import sys
import time


def load(path):
    with open(path) as f:
        doc = json.load(f)
    policy = doc.get("policy", doc)
    net, scaler = policy["net"], policy["scaler"]
    shapes = net["params"]["layout"]["shapes"]
    data = net["params"]["data"]
    # Parameters are column-major matrices, one after the other, in layout order.
    mats, at = [], 0
    for rows, cols in shapes:
        mats.append([[data[at + c * rows + r] for c in range(cols)] for r in range(rows)])
        at += rows * cols
    layers = []
    k = 0
    for layer in net["spec"]["layers"]:
        if layer == "relu":
            layers.append(("relu",))
        elif "affine" in layer:
            # Kept per output (a column of the inputs x outputs weight) for forward's dot
            # products.
            w = mats[k]
            columns = [[w[i][o] for i in range(len(w))] for o in range(len(w[0]))]
            layers.append(("affine", columns, mats[k + 1][0]))
            k += 2
        else:
            sys.exit(f"policy_server.py does not know the layer {layer}")
    return layers, scaler["lo"], scaler["hi"], policy.get("epsilon", 0.0)


def forward(layers, x):
    for layer in layers:
        if layer[0] == "relu":
            x = [max(v, 0.0) for v in x]
        else:
            _, columns, b = layer  # one weight column per output
            # Summed in input order, as the plain loop over inputs would.
            x = [sum(map(operator.mul, x, col)) + bo for col, bo in zip(columns, b)]
    return x


def act(model, state):
    layers, lo, hi, _ = model
    z = [2.0 * (v - l) / (h - l) - 1.0 for v, l, h in zip(state, lo, hi)]
    q = forward(layers, z)
    best = 0
    for a in range(1, len(q)):
        if q[a] > q[best]:
            best = a
    return best, len(q)


def numpy_actor(model):
    import numpy as np

    layers, lo, hi, _ = model
    lo, hi = np.array(lo), np.array(hi)
    # None for a ReLU, (weights inputs x outputs, bias) for an affine layer (`load`
    # keeps an affine layer's weights per output: transposed here).
    mats = [None if layer[0] == "relu" else (np.array(layer[1]).T, np.array(layer[2]))
            for layer in layers]

    def act_batch(states):
        x = 2.0 * (np.asarray(states, dtype=np.float64) - lo) / (hi - lo) - 1.0
        for m in mats:
            x = np.maximum(x, 0.0) if m is None else x @ m[0] + m[1]
        return x.argmax(axis=1).tolist(), x.shape[1]

    return act_batch


def main():
    args = sys.argv[1:]
    flags = {a for a in args if a.startswith("--")}
    crash_after = None
    if "--crash-after" in args:
        crash_after = int(args[args.index("--crash-after") + 1])
    paths = [a for a in args if not a.startswith("--") and not a.isdigit()]
    model = load(paths[0])
    batch_actor = numpy_actor(model) if "--numpy" in flags else None
    answered = 0
    for line in sys.stdin:
        if crash_after is not None and answered >= crash_after:
            sys.exit(3)
        if "--hang" in flags:
            time.sleep(3600)
        request = json.loads(line)
        actions, n = [], 0
        if batch_actor is not None:
            actions, n = batch_actor(request["states"])
        for s in request["states"] if batch_actor is None else []:
            a, n = act(model, s)
            actions.append(a)
        if "--wrong-count" in flags:
            actions = actions[:-1] or [0, 0]
        if "--bad-action" in flags:
            actions[0] = n
        epsilon = model[3]
        # As ssw's network policy: epsilon / n on every action, plus 1 - epsilon on the
        # greedy one.
        rows = [[epsilon / n + (1.0 - epsilon if b == a else 0.0) for b in range(n)]
                for a in actions]
        if "--garbage" in flags:
            print("not json", flush=True)
        elif request.get("request") == "log_probs" and "--no-log-probs" not in flags:
            logs = [math.log(r[a]) if r[a] > 0.0 else None
                    for r, a in zip(rows, request["actions"])]
            print(json.dumps({"log_probs": logs}), flush=True)
        elif "--probabilities" in flags or epsilon > 0.0:
            print(json.dumps({"probabilities": rows}), flush=True)
        else:
            print(json.dumps({"actions": actions}), flush=True)
        answered += 1


if __name__ == "__main__":
    main()

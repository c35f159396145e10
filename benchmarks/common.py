"""What every benchmark task writes (standard library only): the log as D4RL's arrays, the
spec, the candidates in the forms a user holds them (an ssw network policy, a PyTorch-style
linear actor archive, a policy program), the candidate list, and the true values.

A candidate is a dict:

- `{"kind": "greedy", "weight": W, "bias": b, "epsilon": e}`: discrete, the action
  `argmax_a W[a] . s + b[a]` (ties to the lowest index), uniformly random with
  probability `e`; written as an ssw network policy JSON.
- `{"kind": "actor", "weight": W, "bias": b, "squash": "tanh" | "clip"}`: continuous,
  `squash(W s + b)` onto the box; written as a `torch.nn.Sequential(Linear)` state dict
  in `.npz`.
- `{"kind": "program", "controller": NAME, "params": {...}}`: continuous, a controller of
  controllers.py served by serve.py.

`act(candidate, s, rng, low, high)` is the function ssw evaluates, in Python, for the
truth simulations.
"""

import json
import math
import os
import random
import sys
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "scripts"))
from controllers import act as controller_act  # noqa: E402
from npz_fixtures import npy, write_npz  # noqa: E402

GAMMA = 0.99


def act(c, s, rng, low=None, high=None):
    """The candidate's action at state `s` (an int, or a list of floats)."""
    if c["kind"] == "greedy":
        if c["epsilon"] > 0 and rng.random() < c["epsilon"]:
            return rng.randrange(len(c["weight"]))
        return greedy_action(c, s)
    if c["kind"] == "actor":
        raw = [sum(w * x for w, x in zip(row, s)) + b for row, b in zip(c["weight"], c["bias"])]
        if c["squash"] == "tanh":
            return [lo + (math.tanh(x) + 1.0) / 2.0 * (hi - lo) for x, lo, hi in zip(raw, low, high)]
        return [max(lo, min(hi, x)) for x, lo, hi in zip(raw, low, high)]
    return controller_act(c["controller"], c["params"], list(s))


def greedy_action(c, s):
    """A greedy candidate's action at `s` without its random share: `argmax_a W[a] . s +
    b[a]`, ties to the lowest index."""
    q = [sum(w * x for w, x in zip(row, s)) + b for row, b in zip(c["weight"], c["bias"])]
    return max(range(len(q)), key=lambda a: (q[a], -a))


def eps_greedy_prob(greedy, epsilon, k, a):
    """The probability an epsilon-greedy policy over `k` actions whose greedy action is
    `greedy` takes action `a`."""
    return (1.0 - epsilon) * (a == greedy) + epsilon / k


def is_stochastic(c):
    return c["kind"] == "greedy" and c["epsilon"] > 0


STOCHASTIC_ROLLOUTS = 10


def true_values(label, candidates, firsts, rollout):
    """Each candidate's true value over the log's first states: the mean discounted return
    of `rollout(c, i, first, rng)` (which returns `(return, steps)` from first state `i`),
    once per state for a deterministic candidate, `STOCHASTIC_ROLLOUTS` times with the
    streams `label/NAME/i/k` for an epsilon-greedy one; with the mean episode length."""
    truth = {}
    for name, c in candidates.items():
        runs = STOCHASTIC_ROLLOUTS if is_stochastic(c) else 1
        values, lengths = [], []
        for i, first in enumerate(firsts):
            for k in range(runs):
                ret, steps = rollout(c, i, first, random.Random(f"{label}/{name}/{i}/{k}"))
                values.append(ret)
                lengths.append(steps)
        truth[name] = {"value": sum(values) / len(values), "mean_steps": sum(lengths) / len(lengths),
                       "rollouts_per_state": runs}
    return truth


def write_candidate(name, c, directory, lower, upper):
    """Writes candidate `name` under `directory` and returns its line for `--policies`."""
    os.makedirs(directory, exist_ok=True)
    rel = os.path.basename(directory)
    if c["kind"] == "greedy":
        # ssw's network reads x = (s - mid) / half; fold the scaler into the weights.
        mid = [(h + l) / 2 for l, h in zip(lower, upper)]
        half = [(h - l) / 2 for l, h in zip(lower, upper)]
        w, b = c["weight"], c["bias"]
        d, n = len(lower), len(w)
        data = [w[a][i] * half[i] for a in range(n) for i in range(d)]
        data += [sum(w[a][i] * mid[i] for i in range(d)) + b[a] for a in range(n)]
        policy = {
            "net": {
                "spec": {"layers": [{"affine": {"inputs": d, "outputs": n}}]},
                "params": {"layout": {"shapes": [[d, n], [1, n]]}, "data": data},
            },
            "scaler": {"lo": lower, "hi": upper},
            "epsilon": c["epsilon"],
        }
        with open(os.path.join(directory, name + ".json"), "w") as f:
            json.dump(policy, f)
        return f"policy {name}={rel}/{name}.json"
    if c["kind"] == "actor":
        w, b = c["weight"], c["bias"]
        members = [
            ("0.weight", npy("<f8", (len(w), len(w[0])), [x for row in w for x in row])),
            ("0.bias", npy("<f8", (len(b),), b)),
            ("activation", npy("<U4", (), ["relu"])),
            ("action_squash", npy("<U4", (), [c["squash"]])),
        ]
        write_npz(os.path.join(directory, name + ".npz"), members, zipfile.ZIP_STORED)
        return f"policy {name}={rel}/{name}.npz"
    params = " ".join(f"{k}={v!r}" for k, v in c["params"].items())
    serve = os.path.join(HERE, "serve.py")
    return f"policy-command {name}={sys.executable} {serve} {c['controller']} {params}".rstrip()


def write_log(rows, path, propensity=None):
    """Transitions `(s, a, r, s2, terminated, truncated)` as D4RL's arrays: integer
    actions, or float action vectors (n x k); with `propensity(s, a)` (the behavior's
    probability of `a` at `s`), its value per transition as the array `behavior_prob`."""
    n, d = len(rows), len(rows[0][0])
    if isinstance(rows[0][1], int):
        actions = npy("<i8", (n,), [r[1] for r in rows])
    else:
        k = len(rows[0][1])
        actions = npy("<f8", (n, k), [float(x) for r in rows for x in r[1]])
    members = [
        ("observations", npy("<f8", (n, d), [float(x) for r in rows for x in r[0]])),
        ("next_observations", npy("<f8", (n, d), [float(x) for r in rows for x in r[3]])),
        ("actions", actions),
        ("rewards", npy("<f8", (n,), [float(r[2]) for r in rows])),
        ("terminals", npy("|b1", (n,), [bool(r[4]) for r in rows])),
        ("timeouts", npy("|b1", (n,), [bool(r[5]) for r in rows])),
    ]
    if propensity is not None:
        members.append(("behavior_prob", npy("<f8", (n,), [float(propensity(r[0], r[1])) for r in rows])))
    write_npz(path, members, zipfile.ZIP_STORED)


def widened_bounds(rows, margin=0.25, fixed=None):
    """Per feature the log's range (states and next states) widened by `margin` of its
    width on each side (at least 1e-3); `fixed` maps a feature to given bounds."""
    d = len(rows[0][0])
    lower, upper = [], []
    for i in range(d):
        if fixed and i in fixed:
            lo, hi = fixed[i]
        else:
            xs = [r[0][i] for r in rows] + [r[3][i] for r in rows]
            lo, hi = min(xs), max(xs)
            pad = max(margin * (hi - lo), 1e-3)
            lo, hi = lo - pad, hi + pad
        lower.append(float(lo))
        upper.append(float(hi))
    return lower, upper


def write_task(out, meta, rows, spec, candidates, truth, propensity=None):
    """Writes a task's directory: log.npz (with the behavior's `propensity` of each
    logged action when given), spec.json, policies.txt, candidates/, truth.json (name to
    true value) and task.json (what the task is)."""
    os.makedirs(out, exist_ok=True)
    write_log(rows, os.path.join(out, "log.npz"), propensity)
    meta = dict(meta, behavior_prob=propensity is not None)
    with open(os.path.join(out, "spec.json"), "w") as f:
        json.dump(spec, f, indent=2)
    lines = [f"# {meta['name']}'s candidates (benchmarks/)"]
    for name, c in candidates.items():
        lines.append(write_candidate(name, c, os.path.join(out, "candidates"), spec["lower"], spec["upper"]))
    with open(os.path.join(out, "policies.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(out, "truth.json"), "w") as f:
        json.dump({k: v["value"] for k, v in truth.items()}, f, indent=2)
    episodes = sum(1 for r in rows if r[4] or r[5])
    meta = dict(meta, transitions=len(rows), episodes=episodes,
                terminated=sum(1 for r in rows if r[4]), truth=truth)
    with open(os.path.join(out, "task.json"), "w") as f:
        json.dump(meta, f, indent=2)
    return meta

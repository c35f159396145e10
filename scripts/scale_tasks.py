#!/usr/bin/env python3
"""Logs of any size for measuring what `ssw evaluate` costs (docs/performance.md), with
the standard library only:

    python3 scripts/scale_tasks.py pole    TRANSITIONS OUT_DIR [--truth]
    python3 scripts/scale_tasks.py springs TRANSITIONS OUT_DIR [--truth]

writes OUT_DIR/{log.npz, spec.json, policy.json} (and with --truth, truth.json: the
evaluation policy's exact value at the log's initial states and its mean episode
length). The log holds whole episodes, at least TRANSITIONS transitions, under D4RL's
names (observations, next_observations, actions, rewards, terminals, timeouts).

- pole: pole balancing with Gymnasium's CartPole-v1 dynamics (4 features; ends when the
  cart or the pole leaves its region; +1 per step; a 500-step cut), logged by an
  epsilon-noisy linear controller; the evaluation policy pushes by the pole's angle.
- springs: 8 masses on springs in a chain and a step count (17 features; the first mass
  pushed left, not at all or right; a dense cost on the masses' displacements; no
  termination, a 200-step cut), logged by a noisy damping controller; the evaluation
  policy damps the first mass.

Both are deterministic given the seeds: the same command writes the same files.
"""

import json
import math
import os
import random
import sys
import zipfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from npz_fixtures import npy, write_npz  # noqa: E402

GAMMA = 0.99


class Pole:
    """CartPole-v1's dynamics (Gymnasium, Euler integration) as a user task."""

    name = "pole"
    horizon = 500
    n_actions = 2
    hi = [4.8, 10.0, 0.42, 10.0]

    def reset(self, rng):
        return [rng.uniform(-0.05, 0.05) for _ in range(4)]

    def step(self, s, a):
        x, x_dot, th, th_dot = s
        force = 10.0 if a == 1 else -10.0
        cos, sin = math.cos(th), math.sin(th)
        temp = (force + 0.05 * th_dot * th_dot * sin) / 1.1
        th_acc = (9.8 * sin - cos * temp) / (0.5 * (4.0 / 3.0 - 0.1 * cos * cos / 1.1))
        x_acc = temp - 0.05 * th_acc * cos / 1.1
        n = [x + 0.02 * x_dot, x_dot + 0.02 * x_acc, th + 0.02 * th_dot, th_dot + 0.02 * th_acc]
        terminated = abs(n[0]) > 2.4 or abs(n[2]) > 12 * 2 * math.pi / 360
        return n, 1.0, terminated

    def behavior(self, s):
        return 1 if 0.1 * s[1] + s[2] + 0.1 * s[3] > 0 else 0

    behavior_epsilon = 0.4
    # argmax_a W[a] . s: push towards the side the pole leans.
    evaluation = ([[0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 1.0, 0.0]], [0.0, 0.0])

    def spec(self):
        return {"lower": [-h for h in self.hi], "upper": self.hi}


class Springs:
    """A chain of 8 unit masses joined by springs (stiffness 1, damping 0.1), the ends
    tied to walls, the first mass pushed with force -1, 0 or +1; the 17th feature counts
    steps."""

    name = "springs"
    horizon = 200
    n_actions = 3
    masses = 8
    dt = 0.05

    def reset(self, rng):
        p = [rng.uniform(-0.5, 0.5) for _ in range(self.masses)]
        v = [rng.uniform(-0.2, 0.2) for _ in range(self.masses)]
        return p + v + [0.0]

    def step(self, s, a):
        n = self.masses
        p, v, t = s[:n], s[n:2 * n], s[2 * n]
        u = float(a - 1)
        acc = []
        for i in range(n):
            left = p[i - 1] if i > 0 else 0.0
            right = p[i + 1] if i + 1 < n else 0.0
            f = -(2.0 * p[i] - left - right) - 0.1 * v[i] + (u if i == 0 else 0.0)
            acc.append(f)
        v2 = [v[i] + self.dt * acc[i] for i in range(n)]
        p2 = [p[i] + self.dt * v2[i] for i in range(n)]
        cost = sum(x * x for x in p2) / n + 0.01 * u * u
        return p2 + v2 + [t + 1.0], -cost, False

    def behavior(self, s):
        n = self.masses
        x = s[n] + 0.5 * s[0]
        return 0 if x > 0.05 else (2 if x < -0.05 else 1)

    behavior_epsilon = 0.3

    @property
    def evaluation(self):
        d = 2 * self.masses + 1
        w = [[0.0] * d for _ in range(3)]
        for a in range(3):
            u = float(a - 1)
            w[a][0] = -0.5 * u
            w[a][self.masses] = -1.0 * u
        return (w, [0.0, 0.0, 0.0])

    def spec(self):
        n = self.masses
        return {
            "lower": [-3.0] * (2 * n) + [0.0],
            "upper": [3.0] * (2 * n) + [float(self.horizon)],
            "time_feature": 2 * n,
        }


def greedy(policy, s):
    w, b = policy
    q = [sum(wi * si for wi, si in zip(row, s)) + bi for row, bi in zip(w, b)]
    return max(range(len(q)), key=lambda a: (q[a], -a))


def log_episodes(task, transitions, seed):
    rng = random.Random(seed)
    rows, starts = [], []
    episode = 0
    while len(rows) < transitions:
        s = task.reset(rng)
        starts.append(s)
        for t in range(task.horizon):
            if rng.random() < task.behavior_epsilon:
                a = rng.randrange(task.n_actions)
            else:
                a = task.behavior(s)
            s2, r, term = task.step(s, a)
            trunc = not term and t + 1 == task.horizon
            rows.append((s, a, r, s2, term, trunc))
            s = s2
            if term:
                break
        episode += 1
    return rows, starts


def true_value(task, starts):
    values, lengths = [], []
    for s in starts:
        ret, disc = 0.0, 1.0
        for t in range(task.horizon):
            s, r, term = task.step(s, greedy(task.evaluation, s))
            ret += disc * r
            disc *= GAMMA
            if term:
                break
        values.append(ret)
        lengths.append(t + 1)
    return sum(values) / len(values), sum(lengths) / len(lengths)


def network_policy(task, lo, hi):
    """The linear policy as an ssw network on scaled inputs x = (s - mid) / half."""
    w, b = task.evaluation
    d, n = len(lo), len(w)
    mid = [(h + l) / 2 for l, h in zip(lo, hi)]
    half = [(h - l) / 2 for l, h in zip(lo, hi)]
    # column-major inputs x outputs: ws[i][a] = w[a][i] * half[i]
    data = [w[a][i] * half[i] for a in range(n) for i in range(d)]
    data += [sum(w[a][i] * mid[i] for i in range(d)) + b[a] for a in range(n)]
    return {
        "net": {
            "spec": {"layers": [{"affine": {"inputs": d, "outputs": n}}]},
            "params": {"layout": {"shapes": [[d, n], [1, n]]}, "data": data},
        },
        "scaler": {"lo": lo, "hi": hi},
        "epsilon": 0.0,
    }


def write_log(rows, path):
    """Transitions `(s, a, r, s2, terminated, truncated)` as a .npz of D4RL's arrays
    (integer actions, or float actions of shape n x 1)."""
    n, d = len(rows), len(rows[0][0])
    continuous = isinstance(rows[0][1], float)
    actions = (
        npy("<f8", (n, 1), [r[1] for r in rows]) if continuous else npy("<i8", (n,), [r[1] for r in rows])
    )
    members = [
        ("observations", npy("<f8", (n, d), [x for r in rows for x in r[0]])),
        ("next_observations", npy("<f8", (n, d), [x for r in rows for x in r[3]])),
        ("actions", actions),
        ("rewards", npy("<f8", (n,), [r[2] for r in rows])),
        ("terminals", npy("|b1", (n,), [r[4] for r in rows])),
        ("timeouts", npy("|b1", (n,), [r[5] for r in rows])),
    ]
    write_npz(path, members, zipfile.ZIP_STORED)


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    name, transitions, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    task = {"pole": Pole, "springs": Springs}[name]()
    os.makedirs(out, exist_ok=True)
    rows, starts = log_episodes(task, transitions, seed=1)
    n = len(rows)
    write_log(rows, os.path.join(out, "log.npz"))
    spec = {
        "name": f"{name}-{n}",
        "gamma": GAMMA,
        "horizon": task.horizon,
        "n_actions": task.n_actions,
        **task.spec(),
    }
    with open(os.path.join(out, "spec.json"), "w") as f:
        json.dump(spec, f, indent=2)
    with open(os.path.join(out, "policy.json"), "w") as f:
        json.dump(network_policy(task, spec["lower"], spec["upper"]), f)
    summary = f"{name}: {len(starts)} episodes, {n} transitions ({n / len(starts):.1f} steps each)"
    if "--truth" in sys.argv[4:]:
        value, length = true_value(task, starts)
        with open(os.path.join(out, "truth.json"), "w") as f:
            json.dump({"value": value, "mean_steps": length}, f, indent=2)
        summary += f"; evaluation policy value {value:.3f}, {length:.1f} steps"
    print(summary)


if __name__ == "__main__":
    main()

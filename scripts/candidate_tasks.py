#!/usr/bin/env python3
"""Tasks with several candidate policies of known value, for choosing among them with
`ssw evaluate --policies` and for measuring how often its intervals cover the truth
(docs/selection.md). Standard library only:

    python3 scripts/candidate_tasks.py pole  OUT_DIR [--seed S] [--episodes N]
    python3 scripts/candidate_tasks.py reach OUT_DIR [--seed S] [--episodes N]

writes OUT_DIR/{log.npz, spec.json, policies.txt, candidates/..., truth.json}: a log of
N episodes of the behavior policy (D4RL's array names), the task spec, the candidate list
for `--policies`, the candidates, and `truth.json` (candidate name to its true value).

- pole: pole balancing with Gymnasium's CartPole-v1 dynamics (scripts/scale_tasks.py:
  4 features, two actions, ends when the cart or pole leaves its region, +1 a step, a
  500-step cut; the spec declares no rule, so ssw learns when episodes end). Behavior:
  the balancing law `push by 0.1 x' + theta + 0.1 theta'` with 40% random actions.
  Candidates (ssw network policies, epsilon-greedy): that law with 0%, 20%, 40% (the
  behavior itself) and 60% random actions, and a law by the angle alone.
- reach: a point mass driven to the origin (continuous force in [-1, 1]; state x, v and
  a step count; cost x^2 + 0.1 u^2 a step, no termination, a 100-step cut). Behavior:
  `u = -x - v` plus Gaussian noise of standard deviation 0.7, clipped. Candidates (linear
  actors as PyTorch-style .npz, clipped to the bounds): `u = -k (x + v)` for k = 0.1,
  0.25, 0.5, 1, 2.

A candidate's true value is its expected discounted return from the task's initial-state
distribution (what the value over a log's initial states estimates, and what the
intervals are for): the mean over 4000 fresh initial states (a stochastic candidate: one
rollout from each), from the fixed stream 12345, the same for every log. The log comes
from `--seed` (default 1): the same command writes the same files.
"""

import json
import math
import os
import random
import sys
import zipfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from npz_fixtures import npy, write_npz  # noqa: E402
from scale_tasks import Pole, write_log  # noqa: E402

GAMMA = 0.99
TRUTH_STATES = 4000
TRUTH_SEED = 12345


class PoleTask(Pole):
    """CartPole with epsilon-greedy linear candidates."""

    behavior_epsilon = 0.4
    balance = [0.0, 0.1, 1.0, 0.1]
    # name -> (weights of the law s -> push right when w . s > 0, epsilon)
    candidates = {
        "balance-0": (balance, 0.0),
        "balance-20": (balance, 0.2),
        "balance-40": (balance, 0.4),
        "balance-60": (balance, 0.6),
        "angle-0": ([0.0, 0.0, 1.0, 0.0], 0.0),
    }

    def act(self, name, s, rng):
        w, eps = self.candidates[name]
        if eps > 0 and rng.random() < eps:
            return rng.randrange(2)
        return 1 if sum(wi * si for wi, si in zip(w, s)) > 0 else 0

    def behave(self, s, rng):
        if rng.random() < self.behavior_epsilon:
            return rng.randrange(2)
        return 1 if sum(wi * si for wi, si in zip(self.balance, s)) > 0 else 0

    def write_candidate(self, name, directory):
        """An ssw network policy: argmax over (-w . s, w . s), with its epsilon."""
        w, eps = self.candidates[name]
        lo = [-h for h in self.hi]
        # Inputs are scaled to [-1, 1] by the scaler: x = s / hi.
        data = [-wi * h for wi, h in zip(w, self.hi)] + [wi * h for wi, h in zip(w, self.hi)]
        # Column-major inputs x outputs: entry (i, a) at a * d + i.
        policy = {
            "net": {
                "spec": {"layers": [{"affine": {"inputs": 4, "outputs": 2}}]},
                "params": {"layout": {"shapes": [[4, 2], [1, 2]]}, "data": data + [0.0, 0.0]},
            },
            "scaler": {"lo": lo, "hi": self.hi},
            "epsilon": eps,
        }
        path = os.path.join(directory, name + ".json")
        with open(path, "w") as f:
            json.dump(policy, f)
        return os.path.basename(path)

    def spec(self):
        return {"n_actions": 2, "lower": [-h for h in self.hi], "upper": self.hi}


class ReachTask:
    """A point mass on a line pushed to the origin."""

    name = "reach"
    horizon = 100
    dt = 0.1
    gains = {"k0.1": 0.1, "k0.25": 0.25, "k0.5": 0.5, "k1": 1.0, "k2": 2.0}
    candidates = gains

    def reset(self, rng):
        return [rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 0.5), 0.0]

    def step(self, s, u):
        x, v, t = s
        u = max(-1.0, min(1.0, u))
        v2 = v + self.dt * u
        x2 = x + self.dt * v2
        return [x2, v2, t + 1.0], -(x2 * x2 + 0.1 * u * u), False

    def act(self, name, s, rng):
        k = self.gains[name]
        return max(-1.0, min(1.0, -k * (s[0] + s[1])))

    def behave(self, s, rng):
        return max(-1.0, min(1.0, -(s[0] + s[1]) + rng.gauss(0.0, 0.7)))

    def write_candidate(self, name, directory):
        """A linear actor `clip(W s + b)` as torch.nn.Sequential(Linear).state_dict()."""
        k = self.gains[name]
        members = [
            ("0.weight", npy("<f8", (1, 3), [-k, -k, 0.0])),
            ("0.bias", npy("<f8", (1,), [0.0])),
            ("activation", npy("<U4", (), ["relu"])),
            ("action_squash", npy("<U4", (), ["clip"])),
        ]
        path = os.path.join(directory, name + ".npz")
        write_npz(path, members, zipfile.ZIP_STORED)
        return os.path.basename(path)

    def spec(self):
        return {
            "action_low": [-1.0],
            "action_high": [1.0],
            "lower": [-8.0, -3.0, 0.0],
            "upper": [8.0, 3.0, float(self.horizon)],
            "time_feature": 2,
        }


def rollout(task, s, policy, rng):
    """The discounted return from `s` under `policy(s, rng)`."""
    ret, disc = 0.0, 1.0
    for _ in range(task.horizon):
        s, r, term = task.step(s, policy(s, rng))
        ret += disc * r
        disc *= GAMMA
        if term:
            break
    return ret


def true_values(task):
    rng = random.Random(TRUTH_SEED)
    starts = [task.reset(rng) for _ in range(TRUTH_STATES)]
    values = {}
    for name in task.candidates:
        act_rng = random.Random(f"{TRUTH_SEED}/{name}")
        total = sum(rollout(task, list(s), lambda s, r: task.act(name, s, r), act_rng) for s in starts)
        values[name] = total / len(starts)
    return values


def log_episodes(task, episodes, seed):
    rng = random.Random(seed)
    rows = []
    for _ in range(episodes):
        s = task.reset(rng)
        for t in range(task.horizon):
            a = task.behave(s, rng)
            s2, r, term = task.step(s, a)
            trunc = not term and t + 1 == task.horizon
            rows.append((s, a, r, s2, term, trunc))
            s = s2
            if term:
                break
    return rows


def option(name, default):
    if name in sys.argv:
        return int(sys.argv[sys.argv.index(name) + 1])
    return default


def main():
    if len(sys.argv) < 3 or sys.argv[1] not in ("pole", "reach"):
        sys.exit(__doc__)
    task = {"pole": PoleTask, "reach": ReachTask}[sys.argv[1]]()
    out = sys.argv[2]
    seed, episodes = option("--seed", 1), option("--episodes", 100)
    os.makedirs(os.path.join(out, "candidates"), exist_ok=True)
    rows = log_episodes(task, episodes, seed)
    write_log(rows, os.path.join(out, "log.npz"))
    spec = {"name": f"{sys.argv[1]}-seed{seed}", "gamma": GAMMA, "horizon": task.horizon, **task.spec()}
    with open(os.path.join(out, "spec.json"), "w") as f:
        json.dump(spec, f, indent=2)
    with open(os.path.join(out, "policies.txt"), "w") as f:
        f.write(f"# {sys.argv[1]}'s candidates (scripts/candidate_tasks.py)\n")
        for name in task.candidates:
            f.write(f"policy {name}=candidates/{task.write_candidate(name, os.path.join(out, 'candidates'))}\n")
    truth = true_values(task)
    with open(os.path.join(out, "truth.json"), "w") as f:
        json.dump(truth, f, indent=2)
    steps = len(rows) / episodes
    print(f"{sys.argv[1]} seed {seed}: {episodes} episodes, {len(rows)} transitions ({steps:.1f} steps each); "
          + ", ".join(f"{k} {v:.3f}" for k, v in truth.items()))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""The benchmark's standard-library tasks (no Gymnasium needed), the dynamics of
scripts/candidate_tasks.py and scripts/scale_tasks.py:

    python3 benchmarks/tasks_classic.py TASK OUT_DIR [--episodes N] [--seed S]

writes OUT_DIR as common.write_task describes. The benchmark's log is seed 1 (the
default); another seed draws an independent log of the same task, with its own first
states and so its own true values (scripts/coverage.py measures coverage over them). A candidate's true value is the mean over
the log's first states of its discounted return (gamma 0.99) to the task's time limit:
one rollout per state for a deterministic candidate (exact), the mean of 10 seeded
rollouts for an epsilon-greedy one.

- pole: CartPole-v1's dynamics, 2 actions, ends when the cart or pole leaves its region
  (learned: the spec declares no rule), 500-step limit; behavior the balancing law with
  40% random actions; candidates that law with 0/20/60% random actions and a law by the
  angle alone.
- reach: a point mass pushed to the origin, 1 force in [-1, 1], the step count as a time
  feature, 100-step limit, no termination; behavior `-(x + v)` plus N(0, 0.7);
  candidates linear actors `-k (x + v)` clipped, k = 0.1, 0.5, 1, 2 (k 2 saturates).
- springs: 8 masses on springs and the step count (17 features), 3 actions (push the
  first mass left, not, right), 200-step limit, no termination; behavior a threshold
  damping law with 30% random actions; candidates linear greedy laws: damping by the
  first mass's position and velocity, by its velocity alone, idle (never push), and
  pushing with the motion.
"""

import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scripts"))
from candidate_tasks import PoleTask, ReachTask  # noqa: E402
from common import GAMMA, act, eps_greedy_prob, true_values, write_task  # noqa: E402
from scale_tasks import Springs  # noqa: E402

SEED = 1


def greedy(w, epsilon, b=None):
    return {"kind": "greedy", "weight": w, "bias": b or [0.0] * len(w), "epsilon": epsilon}


def pole():
    t = PoleTask()
    w = t.balance
    neg = [-x for x in w]
    angle = [0.0, 0.0, 1.0, 0.0]
    cands = {
        "balance-0": greedy([neg, w], 0.0),
        "balance-20": greedy([neg, w], 0.2),
        "balance-60": greedy([neg, w], 0.6),
        "angle-0": greedy([[-x for x in angle], angle], 0.0),
    }
    spec = {"n_actions": 2, "lower": [-h for h in t.hi], "upper": list(t.hi)}
    kind = "classic, 4 features, 2 actions, 500-step limit, terminates (learned)"

    def prob(s, a):
        greedy = 1 if sum(wi * si for wi, si in zip(t.balance, s)) > 0 else 0
        return eps_greedy_prob(greedy, t.behavior_epsilon, 2, a)

    return (t, cands, spec, kind, "the balancing law with 40% random actions",
            lambda s, rng: t.behave(s, rng), prob)


def reach():
    t = ReachTask()
    cands = {f"k{k}": {"kind": "actor", "weight": [[-k, -k, 0.0]], "bias": [0.0], "squash": "clip"}
             for k in (0.1, 0.5, 1.0, 2.0)}
    kind = "classic, 2 features + step, 1 force, 100-step limit, no termination"
    # A clipped Gaussian has atoms at the bounds, and the candidates are deterministic: no
    # propensities (the importance-sampling family needs a stochastic candidate).
    return (t, cands, t.spec(), kind, "-(x + v) plus N(0, 0.7), clipped",
            lambda s, rng: [t.behave(s, rng)], None)


def springs():
    t = Springs()
    d = 2 * t.masses + 1

    def law(gp, gv):
        w = [[0.0] * d for _ in range(3)]
        for a in range(3):
            u = float(a - 1)
            w[a][0], w[a][t.masses] = -gp * u, -gv * u
        return w

    cands = {
        "damp": greedy(law(0.5, 1.0), 0.0),
        "velocity": greedy(law(0.0, 1.0), 0.0),
        "idle": greedy([[0.0] * d] * 3, 0.0, [0.0, 1.0, 0.0]),
        "anti": greedy(law(-0.5, -1.0), 0.0),
    }

    def behave(s, rng):
        return rng.randrange(3) if rng.random() < t.behavior_epsilon else t.behavior(s)

    def prob(s, a):
        return eps_greedy_prob(t.behavior(s), t.behavior_epsilon, 3, a)

    kind = "classic, 16 features + step, 3 actions, 200-step limit, no termination"
    return (t, cands, {"n_actions": 3, **t.spec()}, kind,
            "a threshold damping law with 30% random actions", behave, prob)


TASKS = {"pole": pole, "reach": reach, "springs": springs}


def episode(task, s, policy, rng):
    rows = []
    for step in range(task.horizon):
        a = policy(s, rng)
        s2, r, term = task.step(s, a[0] if isinstance(a, list) and len(a) == 1 and isinstance(task, ReachTask) else a)
        rows.append((s, a, r, s2, term, not term and step + 1 == task.horizon))
        s = s2
        if term:
            break
    return rows


def build(name, out, episodes):
    task, cands, spec, kind, behavior_text, behave, prob = TASKS[name]()
    low, high = spec.get("action_low"), spec.get("action_high")
    rng = random.Random(f"{SEED}/{name}")
    rows, firsts = [], []
    for _ in range(episodes):
        s = task.reset(rng)
        firsts.append(list(s))
        rows += episode(task, s, behave, rng)
    spec = {"name": name, "gamma": GAMMA, "horizon": task.horizon, **spec}
    def rollout(c, i, first, rng):
        ep = episode(task, list(first), lambda s, r: act(c, s, r, low, high), rng)
        return sum(GAMMA ** j * row[2] for j, row in enumerate(ep)), len(ep)

    truth = true_values(f"{SEED}/{name}", cands, firsts, rollout)
    meta = {"name": name, "env": f"scripts' {name}", "kind": kind, "behavior": behavior_text,
            "horizon": task.horizon, "time_feature": "time_feature" in spec,
            "candidates": {k: ("linear actor (clip), .npz" if c["kind"] == "actor"
                               else f"linear greedy network, epsilon {c['epsilon']}") for k, c in cands.items()}}
    return write_task(out, meta, rows, spec, cands, truth, prob)


def main():
    if len(sys.argv) < 3 or sys.argv[1] not in TASKS:
        sys.exit(__doc__)
    episodes = int(sys.argv[sys.argv.index("--episodes") + 1]) if "--episodes" in sys.argv else 100
    global SEED
    SEED = int(sys.argv[sys.argv.index("--seed") + 1]) if "--seed" in sys.argv else SEED
    meta = build(sys.argv[1], sys.argv[2], episodes)
    print(f"{meta['name']}: {meta['episodes']} episodes, {meta['transitions']} transitions, "
          f"{meta['terminated']} terminated; truth " +
          ", ".join(f"{k} {v['value']:.3f} ({v['mean_steps']:.0f} steps)" for k, v in meta["truth"].items()))


if __name__ == "__main__":
    main()

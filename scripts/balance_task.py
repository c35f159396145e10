#!/usr/bin/env python3
"""The `balance` task of fixtures/evaluate/: a task whose episodes end when the state
leaves a region, with its log, spec, evaluation policy and exact value.

    python3 scripts/balance_task.py fixtures/evaluate

(standard library only) writes, in that directory:

- balance-log.csv: 500 episodes of an epsilon-noisy behavior policy, with Gymnasium's
  `terminated,truncated` columns (an episode is truncated at the horizon, 200 steps);
- balance-spec.json: the task as a user declares it without knowing when episodes end
  (bounds, no goal, no time feature), so `ssw evaluate` learns the termination;
- balance-spec-declared.json: the same task with the rule declared (`terminate_outside`);
- balance-policy.json: the greedy linear evaluation policy as an ssw network policy;
- balance-truth.json: its exact value at the log's initial states and its mean episode
  length from them.

The task: an unstable point on a line, state (x, v), actions push left, not at all, or
right. With dt = 0.1: v' = v + dt (2 x + u) and x' = x + dt v', u in {-1, 0, 1}; the
reward is +1 per step and the episode terminates when |x'| > 1. The dynamics and the
evaluation policy are deterministic, so one rollout per initial state gives its exact
discounted return; the value is their mean over the log's episodes (what `ssw evaluate`
estimates). Everything derives from the fixed seed: the same command writes the same
files.
"""

import json
import os
import random
import sys

GAMMA = 0.99
HORIZON = 200
DT = 0.1
EPISODES = 500
BOUND = 1.0
# Declared bounds: x up to the overshoot of a terminating step, v beyond any reachable speed.
LOWER, UPPER = [-1.5, -3.0], [1.5, 3.0]
# Behavior: push against x + 1.0 v (damped), half the actions random.
BEHAVIOR = (1.0, 0.5)
# Evaluation: push against x alone (undamped: oscillations grow until the point escapes,
# from most initial states within the horizon), greedy.
EVALUATION = 0.0
# The pull away from the centre: beyond |x| = 0.5 no push holds the point.
PULL = 2.0


def step(x, v, a):
    u = a - 1
    v2 = v + DT * (PULL * x + u)
    x2 = x + DT * v2
    return x2, v2, abs(x2) > BOUND


def greedy(c, x, v):
    """argmax of the linear Q: (x + c v, 0.05, -(x + c v)) for actions (left, none, right)."""
    q = [x + c * v, 0.05, -(x + c * v)]
    return max(range(3), key=lambda a: q[a])


def log_episodes(rng):
    c, eps = BEHAVIOR
    rows = []
    starts = []
    for e in range(EPISODES):
        x, v = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
        starts.append((x, v))
        for t in range(HORIZON):
            a = rng.randrange(3) if rng.random() < eps else greedy(c, x, v)
            x2, v2, term = step(x, v, a)
            trunc = not term and t + 1 == HORIZON
            rows.append((e, t, x, v, a, 1.0, x2, v2, term, trunc))
            x, v = x2, v2
            if term:
                break
    return rows, starts


def value_from(x, v):
    ret, disc = 0.0, 1.0
    for t in range(HORIZON):
        x, v, term = step(x, v, greedy(EVALUATION, x, v))
        ret += disc
        disc *= GAMMA
        if term:
            return ret, t + 1
    return ret, HORIZON


def network_policy():
    """The evaluation policy as a one-layer ssw network on inputs scaled to [-1, 1]."""
    c = EVALUATION
    w = [[1.0, c], [0.0, 0.0], [-1.0, -c]]  # per action, on (x, v)
    b = [0.0, 0.05, 0.0]
    mid = [(h + l) / 2 for l, h in zip(LOWER, UPPER)]
    half = [(h - l) / 2 for l, h in zip(LOWER, UPPER)]
    # w s + b = (w * half) z + (w mid + b), z = (s - mid) / half.
    ws = [[w[a][j] * half[j] for a in range(3)] for j in range(2)]  # inputs x outputs
    bs = [sum(w[a][j] * mid[j] for j in range(2)) + b[a] for a in range(3)]
    data = [ws[j][a] for a in range(3) for j in range(2)] + bs  # column-major
    return {
        "net": {
            "spec": {"layers": [{"affine": {"inputs": 2, "outputs": 3}}]},
            "params": {"layout": {"shapes": [[2, 3], [1, 3]]}, "data": data},
        },
        "scaler": {"lo": LOWER, "hi": UPPER},
        "epsilon": 0.0,
    }


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "fixtures/evaluate"
    os.makedirs(out, exist_ok=True)
    rng = random.Random(22)
    rows, starts = log_episodes(rng)
    with open(f"{out}/balance-log.csv", "w") as f:
        f.write("episode,t,s0,s1,action,reward,next_s0,next_s1,terminated,truncated\n")
        for e, t, x, v, a, r, x2, v2, term, trunc in rows:
            flags = f"{'true' if term else 'false'},{'true' if trunc else 'false'}"
            f.write(f"{e},{t},{x!r},{v!r},{a},{r!r},{x2!r},{v2!r},{flags}\n")
    spec = {
        "name": "balance",
        "gamma": GAMMA,
        "horizon": HORIZON,
        "n_actions": 3,
        "lower": LOWER,
        "upper": UPPER,
    }
    with open(f"{out}/balance-spec.json", "w") as f:
        json.dump(spec, f, indent=2)
        f.write("\n")
    declared = dict(spec, terminate_outside={"lower": [-BOUND, None], "upper": [BOUND, None]})
    with open(f"{out}/balance-spec-declared.json", "w") as f:
        json.dump(declared, f, indent=2)
        f.write("\n")
    with open(f"{out}/balance-policy.json", "w") as f:
        json.dump(network_policy(), f)
        f.write("\n")
    results = [value_from(x, v) for x, v in starts]
    value = sum(r for r, _ in results) / len(results)
    mean_steps = sum(n for _, n in results) / len(results)
    terminated = sum(1 for r in rows if r[8])
    log_mean = len(rows) / EPISODES
    with open(f"{out}/balance-truth.json", "w") as f:
        json.dump(
            {
                "value": value,
                "mean_steps": mean_steps,
                "log_mean_steps": log_mean,
                "log_terminated_episodes": terminated,
            },
            f,
            indent=2,
        )
        f.write("\n")
    print(
        f"balance: {EPISODES} episodes, {len(rows)} transitions ({log_mean:.1f} steps each, "
        f"{terminated} terminated); evaluation policy value {value:.4f}, {mean_steps:.1f} steps"
    )


if __name__ == "__main__":
    main()

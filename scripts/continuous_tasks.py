#!/usr/bin/env python3
"""Continuous-action users' tasks from Gymnasium for `ssw evaluate`: a logged data set (CSV
and NumPy archive), a task spec, an evaluation policy served as a program, and the
policy's true value.

    pip install gymnasium numpy
    python3 scripts/continuous_tasks.py pendulum OUT_DIR [EPISODES]
    python3 scripts/continuous_tasks.py mountaincar OUT_DIR [EPISODES]

- pendulum: Gymnasium's Pendulum-v1 (no termination, a dense cost, cut at 200 steps).
  The state is Gymnasium's observation (cos, sin, angular velocity) with the step `t`
  appended as a time feature. Evaluation policy: `fixtures/evaluate/pendulum/policy.py`
  (energy swing-up, then a balancing law); behavior: the same law with Gaussian noise of
  standard deviation 1 on the torque, clipped to [-2, 2].
- mountaincar: Gymnasium's MountainCarContinuous-v0 (terminates at the goal x >= 0.45
  with a +100 bonus, a cost of 0.1 u^2 per step, cut at 999 steps), the step `t`
  appended. Evaluation policy: `fixtures/evaluate/mountaincar-continuous/policy.py`
  (push with the velocity); behavior: the same push with Gaussian noise of standard
  deviation 0.8, clipped to [-1, 1]. The spec declares the goal.

Writes OUT_DIR/{log.csv, log.npz, spec.json, truth.json}. The CSV is ssw's
(`episode,t,s0..,a0,reward,next_s0..,terminated,truncated`); the archive holds D4RL's
arrays (observations, actions n x 1, rewards, terminals, timeouts, next_observations).
`truth.json` holds the evaluation policy's true value at the log's initial states: the
mean of its discounted return from each episode's first state (the dynamics and the
policy are deterministic, so one rollout per state is exact). Nothing here is random
beyond the seeds given: the same command writes the same files.
"""

import importlib.util
import json
import math
import os
import sys

import gymnasium as gym
import numpy as np

GAMMA = 0.99
HERE = os.path.dirname(os.path.abspath(__file__))
FIXTURES = os.path.join(HERE, "..", "fixtures", "evaluate")


def load_policy_module(path):
    spec = importlib.util.spec_from_file_location("policy", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def pendulum():
    policy = load_policy_module(os.path.join(FIXTURES, "pendulum", "policy.py"))
    return dict(
        env="Pendulum-v1",
        horizon=200,
        lower=[-1.0, -1.0, -8.0, 0.0],
        upper=[1.0, 1.0, 8.0, 200.0],
        low=-2.0,
        high=2.0,
        noise=1.0,
        act=lambda obs: policy.torque(float(obs[0]), float(obs[1]), float(obs[2])),
        set_state=lambda env, inner: setattr(env.unwrapped, "state", inner.copy()),
        inner_state=lambda env: np.array(env.unwrapped.state, dtype=float),
        goal=None,
    )


def mountaincar():
    path = os.path.join(FIXTURES, "mountaincar-continuous", "policy.py")
    policy = load_policy_module(path)
    return dict(
        env="MountainCarContinuous-v0",
        horizon=999,
        # Gymnasium's float32 observations reach -1.2000000476837158: bounds with a margin.
        lower=[-1.21, -0.071, 0.0],
        upper=[0.61, 0.071, 999.0],
        low=-1.0,
        high=1.0,
        noise=0.8,
        act=lambda obs: policy.push(float(obs[0]), float(obs[1])),
        set_state=lambda env, inner: setattr(env.unwrapped, "state", inner.copy()),
        inner_state=lambda env: np.array(env.unwrapped.state, dtype=float),
        goal={"lower": [0.45, None, None], "upper": [None, None, None]},
    )


def with_time(obs, t):
    return [float(v) for v in obs] + [float(t)]


def log_episodes(task, episodes, seed):
    """The behavior's episodes: rows of (episode, t, s, a, r, s', terminated, truncated)."""
    env = gym.make(task["env"])
    rng = np.random.default_rng(seed)
    rows, starts = [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        starts.append(task["inner_state"](env))
        for t in range(task["horizon"]):
            u = task["act"](obs) + rng.normal(0.0, task["noise"])
            u = min(task["high"], max(task["low"], u))
            nxt, r, term, trunc, _ = env.step(np.array([u], dtype=np.float64))
            trunc = trunc or t + 1 == task["horizon"]
            rows.append((e, t, with_time(obs, t), u, float(r), with_time(nxt, t + 1), term, trunc and not term))
            obs = nxt
            if term or trunc:
                break
    return rows, starts


def true_value(task, starts):
    """The evaluation policy's mean discounted return from each start, and its mean length."""
    env = gym.make(task["env"])
    returns, lengths = [], []
    for inner in starts:
        obs, _ = env.reset(seed=0)
        task["set_state"](env, inner)
        obs = env.unwrapped._get_obs() if hasattr(env.unwrapped, "_get_obs") else np.array(inner, dtype=np.float32)
        ret, disc = 0.0, 1.0
        for t in range(task["horizon"]):
            u = task["act"](obs)
            obs, r, term, trunc, _ = env.step(np.array([u], dtype=np.float64))
            ret += disc * float(r)
            disc *= GAMMA
            if term or trunc or t + 1 == task["horizon"]:
                lengths.append(t + 1)
                break
        returns.append(ret)
    return float(np.mean(returns)), float(np.mean(lengths))


def write_csv(path, rows, d):
    header = ["episode", "t"] + [f"s{j}" for j in range(d)] + ["a0", "reward"]
    header += [f"next_s{j}" for j in range(d)] + ["terminated", "truncated"]
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for e, t, s, a, r, s2, term, trunc in rows:
            fields = [str(e), str(t)] + [repr(v) for v in s] + [repr(a), repr(r)]
            fields += [repr(v) for v in s2] + [str(term).lower(), str(trunc).lower()]
            f.write(",".join(fields) + "\n")


def write_npz(path, rows):
    np.savez(
        path,
        observations=np.array([r[2] for r in rows]),
        actions=np.array([[r[3]] for r in rows]),
        rewards=np.array([r[4] for r in rows]),
        next_observations=np.array([r[5] for r in rows]),
        terminals=np.array([r[6] for r in rows]),
        timeouts=np.array([r[7] for r in rows]),
    )


def main():
    if len(sys.argv) not in (3, 4) or sys.argv[1] not in ("pendulum", "mountaincar"):
        sys.exit(__doc__)
    name, out = sys.argv[1], sys.argv[2]
    episodes = int(sys.argv[3]) if len(sys.argv) == 4 else 100
    task = pendulum() if name == "pendulum" else mountaincar()
    os.makedirs(out, exist_ok=True)
    rows, starts = log_episodes(task, episodes, seed=1000)
    d = len(task["lower"])
    write_csv(os.path.join(out, "log.csv"), rows, d)
    write_npz(os.path.join(out, "log.npz"), rows)
    spec = {
        "name": f"{name}-continuous-user-task",
        "gamma": GAMMA,
        "horizon": task["horizon"],
        "action_low": [task["low"]],
        "action_high": [task["high"]],
        "lower": task["lower"],
        "upper": task["upper"],
        "time_feature": d - 1,
    }
    if task["goal"]:
        spec["goal"] = task["goal"]
    with open(os.path.join(out, "spec.json"), "w") as f:
        json.dump(spec, f, indent=2)
        f.write("\n")
    value, length = true_value(task, starts)
    behavior_return = np.mean([
        sum(GAMMA ** r[1] * r[4] for r in rows if r[0] == e) for e in range(episodes)
    ])
    truth = {
        "value": value,
        "mean_length": length,
        "episodes": episodes,
        "transitions": len(rows),
        "behavior_value": float(behavior_return),
        "terminated_episodes": int(sum(1 for r in rows if r[6])),
    }
    with open(os.path.join(out, "truth.json"), "w") as f:
        json.dump(truth, f, indent=2)
        f.write("\n")
    print(json.dumps(truth))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Users' tasks from Gymnasium for `ssw evaluate`: a logged data set, a task spec, a
linear evaluation policy (as an ssw network policy) and its true value.

    pip install gymnasium numpy
    python3 scripts/gymnasium_tasks.py acrobot OUT_DIR      # Acrobot-v1 (double-pendulum swing-up)
    python3 scripts/gymnasium_tasks.py cartpole OUT_DIR     # CartPole-v1 (pole balancing)

writes OUT_DIR/{log.csv, spec.json, policy.json, truth.json}. The log is ssw's CSV with
Gymnasium's end flags (`episode,t,s0..,action,reward,next_s0..,terminated,truncated`),
logged by an epsilon-noisy linear behavior policy from
seeded resets. The evaluation policy is greedy and linear: `argmax_a W[a] . s + b[a]`,
written as a one-layer ssw network whose input scaler maps the spec's bounds to
[-1, 1] (the weights are folded through it, so the network computes exactly that
argmax). `truth.json` holds its true value at the log's initial states: the mean over
episodes of its discounted return from each episode's first state (the dynamics and the
policy are deterministic, so one rollout per state is exact), and the mean episode
length.

Nothing here is random beyond the seeds given: the same command writes the same files.
"""

import json
import os
import sys

import gymnasium as gym
import numpy as np

GAMMA = 0.99


def acrobot():
    """Acrobot-v1: reward -1 per step, 0 on the step that ends the episode."""
    # Gymnasium clips the velocities to 4 pi and 9 pi in float32, a hair above the f64 values.
    hi = [1.0, 1.0, 1.0, 1.0, 12.6, 28.3]
    # Torque against the first joint's velocity and with the second's (behavior, with 30%
    # random actions: 120.2 steps on average), and with the second joint's velocity alone
    # (the evaluation policy: 92.0 steps from the logged initial states).
    w = np.array([[0, 0, 0, 0, 1.0, -1.0], [0, 0, 0, 0, 0, 0], [0, 0, 0, 0, -1.0, 1.0]])
    b = np.zeros(3)
    w_e = np.array([[0, 0, 0, 0, 0, -1.0], [0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1.0]])
    return dict(
        env="Acrobot-v1",
        episodes=500,
        horizon=500,
        lower=[-h for h in hi],
        upper=hi,
        behavior=(w, b, 0.3),
        evaluation=(w_e, b),
        set_state=lambda env, state: setattr(env.unwrapped, "state", state.copy()),
        inner_state=lambda env: np.array(env.unwrapped.state, dtype=float),
    )


def cartpole():
    """CartPole-v1: reward +1 per step; ends when the cart or the pole leaves a region."""
    hi = [4.8, 10.0, 0.42, 10.0]
    # Push towards the side the pole leans and moves to, with a little of the cart's
    # velocity (behavior, with 40% random actions: 108.5 steps on average), and on the
    # pole's angle alone (the evaluation policy: 42.0 steps from the logged initial states).
    w = np.array([[0.0, -0.1, -1.0, -0.1], [0.0, 0.1, 1.0, 0.1]])
    b = np.zeros(2)
    w_e = np.array([[0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return dict(
        env="CartPole-v1",
        episodes=1000,
        horizon=500,
        lower=[-h for h in hi],
        upper=hi,
        behavior=(w, b, 0.4),
        evaluation=(w_e, b),
        set_state=lambda env, state: setattr(env.unwrapped, "state", state.copy()),
        inner_state=lambda env: np.array(env.unwrapped.state, dtype=float),
    )


def act(w, b, s):
    q = w @ s + b
    return int(np.argmax(q))


def log_episodes(task, seed):
    env = gym.make(task["env"], max_episode_steps=task["horizon"])
    rng = np.random.default_rng(seed)
    w, b, eps = task["behavior"]
    rows, starts = [], []
    for e in range(task["episodes"]):
        s, _ = env.reset(seed=seed * 100_000 + e)
        starts.append(task["inner_state"](env))
        t = 0
        while True:
            a = int(rng.integers(w.shape[0])) if rng.random() < eps else act(w, b, s)
            s2, r, term, trunc, _ = env.step(a)
            rows.append((e, t, s, a, r, s2, term, trunc))
            s, t = s2, t + 1
            if term or trunc:
                break
    return rows, starts


def true_value(task, starts):
    env = gym.make(task["env"], max_episode_steps=task["horizon"])
    w, b = task["evaluation"]
    values, lengths = [], []
    for state in starts:
        env.reset(seed=0)
        task["set_state"](env, state)
        s = env.unwrapped._get_ob() if hasattr(env.unwrapped, "_get_ob") else np.array(state)
        ret, disc, n = 0.0, 1.0, 0
        while True:
            s, r, term, trunc, _ = env.step(act(w, b, s))
            ret += disc * r
            disc *= GAMMA
            n += 1
            if term or trunc:
                break
        values.append(ret)
        lengths.append(n)
    return float(np.mean(values)), float(np.mean(lengths))


def network_policy(task):
    """The linear policy as an ssw network on scaled inputs: x = (s - mid) / half."""
    w, b = task["evaluation"]
    lo, hi = np.array(task["lower"]), np.array(task["upper"])
    mid, half = (hi + lo) / 2, (hi - lo) / 2
    # w s + b = (w * half) x + (w mid + b).
    ws = (w * half).T  # inputs x outputs
    bs = w @ mid + b
    d, n = ws.shape
    data = [float(v) for v in ws.flatten(order="F")] + [float(v) for v in bs]
    return {
        "net": {
            "spec": {"layers": [{"affine": {"inputs": d, "outputs": n}}]},
            "params": {"layout": {"shapes": [[d, n], [1, n]]}, "data": data},
        },
        "scaler": {"lo": [float(v) for v in lo], "hi": [float(v) for v in hi]},
        "epsilon": 0.0,
    }


def main():
    name, out = sys.argv[1], sys.argv[2]
    task = {"acrobot": acrobot, "cartpole": cartpole}[name]()
    os.makedirs(out, exist_ok=True)
    rows, starts = log_episodes(task, seed=1)
    d = len(task["lower"])
    with open(f"{out}/log.csv", "w") as f:
        cols = ",".join(f"s{i}" for i in range(d))
        ncols = ",".join(f"next_s{i}" for i in range(d))
        f.write(f"episode,t,{cols},action,reward,{ncols},terminated,truncated\n")
        flag = lambda b: "true" if b else "false"
        for e, t, s, a, r, s2, term, trunc in rows:
            sv = ",".join(repr(float(x)) for x in s)
            nv = ",".join(repr(float(x)) for x in s2)
            f.write(f"{e},{t},{sv},{a},{repr(float(r))},{nv},{flag(term)},{flag(trunc)}\n")
    spec = {
        "name": f"{name}-from-gymnasium",
        "gamma": GAMMA,
        "horizon": task["horizon"],
        "n_actions": int(task["evaluation"][0].shape[0]),
        "lower": task["lower"],
        "upper": task["upper"],
    }
    with open(f"{out}/spec.json", "w") as f:
        json.dump(spec, f, indent=2)
    with open(f"{out}/policy.json", "w") as f:
        json.dump(network_policy(task), f)
    value, length = true_value(task, starts)
    steps = len(rows) / task["episodes"]
    with open(f"{out}/truth.json", "w") as f:
        json.dump({"value": value, "mean_steps": length, "log_mean_steps": steps}, f, indent=2)
    print(f"{name}: {task['episodes']} episodes, {len(rows)} transitions ({steps:.1f} steps each);"
          f" evaluation policy value {value:.3f}, {length:.1f} steps")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Writes fixtures/gymnasium-pendulum-v1.jsonl: Gymnasium's Pendulum-v1 stepped with
random torques, so the Rust Pendulum (src/env/pendulum.rs) can be checked against it.

Each line is one episode: the initial internal state (theta, theta_dot), the torques
applied (float64, some outside [-2, 2] so the clip is exercised), the internal state
after each step and each reward. Torques are passed as float64 arrays, as a float64
policy's output would be; with float32 torques NumPy computes `3.0 * u` and
`0.001 * u**2` in float32.

    python3 -m pip install gymnasium numpy
    python3 scripts/pendulum_replay.py > fixtures/gymnasium-pendulum-v1.jsonl
"""

import json
import sys

import gymnasium as gym
import numpy as np


def main():
    rng = np.random.default_rng(20261217)
    env = gym.make("Pendulum-v1")
    out = sys.stdout
    for episode in range(5):
        env.reset(seed=1000 + episode)
        th0, thdot0 = (float(v) for v in env.unwrapped.state)
        torques, after, rewards = [], [], []
        truncated = False
        while not truncated:
            u = float(rng.uniform(-2.5, 2.5))
            _, reward, terminated, truncated, _ = env.step(np.array([u], dtype=np.float64))
            assert not terminated
            torques.append(u)
            after.append([float(v) for v in env.unwrapped.state])
            rewards.append(float(reward))
        record = {
            "gymnasium": gym.__version__,
            "numpy": np.__version__,
            "initial_state": [th0, thdot0],
            "torques": torques,
            "states_after": after,
            "rewards": rewards,
        }
        out.write(json.dumps(record) + "\n")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Exports a small Flax (JAX) MLP with the README's export lines and records what Flax
itself computes, so that `tests/it/npz.rs` checks ssw reads such an archive as Flax runs it:
float32 weights transposed from Flax's `in x out` kernels (numpy then stores them in
Fortran order), ReLU, inputs scaled from the spec's bounds onto [-1, 1].

Writes fixtures/evaluate/flax-policy.npz and fixtures/evaluate/flax-policy-scores.json
(states, Flax's Q values and greedy actions). Needs `pip install jax flax numpy`.

Usage: python3 scripts/flax_policy.py [REPO_ROOT]
"""

import json
import os
import sys

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np


class MLP(nn.Module):
    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(64)(x))
        x = nn.relu(nn.Dense(64)(x))
        return nn.Dense(3)(x)


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    out = os.path.join(root, "fixtures", "evaluate")
    lo = np.array([-1.2, -0.07, 0.0])
    hi = np.array([0.6, 0.07, 300.0])
    model = MLP()
    params = model.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)))

    # The README's export lines.
    p = params["params"]
    layers = sorted(p, key=lambda name: int(name.split("_")[1]))  # Dense_0, Dense_1, ...
    arrays = {}
    for i, name in enumerate(layers):
        arrays[f"{2 * i}.weight"] = np.asarray(p[name]["kernel"]).T  # Flax stores in x out
        arrays[f"{2 * i}.bias"] = np.asarray(p[name]["bias"])
    np.savez(os.path.join(out, "flax-policy.npz"), **arrays, activation="relu",
             input_low=lo, input_high=hi)

    rng = np.random.default_rng(0)
    states = lo + (hi - lo) * rng.random((32, 3))
    scaled = 2.0 * (states - lo) / (hi - lo) - 1.0
    q = np.asarray(model.apply(params, jnp.asarray(scaled, dtype=jnp.float32)), dtype=np.float64)
    with open(os.path.join(out, "flax-policy-scores.json"), "w") as f:
        json.dump({"states": states.tolist(), "q": q.tolist(),
                   "greedy": q.argmax(axis=1).tolist()}, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()

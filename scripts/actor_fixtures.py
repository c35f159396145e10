#!/usr/bin/env python3
"""Writes PyTorch-exported Pendulum actors and the actions PyTorch computes with them, so
`ssw`'s actor conventions (src/data/policy_npz.rs) can be checked against a framework:

- fixtures/evaluate/pendulum/td3-actor.npz: TD3/DDPG, `max_action * tanh(net(s))`
- fixtures/evaluate/pendulum/linear-actor.npz: a linear output clipped to the bounds,
  inputs normalised by a mean and std
- fixtures/evaluate/pendulum/sac-actor.npz: SAC, a mean head and a log-std head on one
  trunk, `max_action * tanh(mean + exp(clamp(log_std, -20, 2)) * eps)`
- fixtures/evaluate/pendulum/ppo-actor.npz: PPO, a state-independent `log_std`,
  `clip(mean + exp(log_std) * eps, -2, 2)`
- fixtures/evaluate/pendulum/actor-actions.json: states, standard normal draws `eps` and
  each actor's actions from PyTorch in float32 (as trained) and float64

Weights are saved as float32, as `state_dict()` holds them.

    python3 -m pip install torch numpy
    python3 scripts/actor_fixtures.py
"""

import json
import math
import os

import numpy as np
import torch
from torch import nn

OUT = os.path.join(os.path.dirname(__file__), "..", "fixtures", "evaluate", "pendulum")
MAX_ACTION = 2.0


def mlp(widths, act):
    layers = []
    for i in range(len(widths) - 1):
        if i > 0:
            layers.append(act())
        layers.append(nn.Linear(widths[i], widths[i + 1]))
    return nn.Sequential(*layers)


def arrays(sd):
    return {k: v.detach().cpu().numpy().astype(np.float32) for k, v in sd.items()}


def main():
    torch.manual_seed(7)
    rng = np.random.default_rng(11)
    os.makedirs(OUT, exist_ok=True)
    theta = rng.uniform(-math.pi, math.pi, 16)
    states = np.stack(
        [np.cos(theta), np.sin(theta), rng.uniform(-8, 8, 16), rng.integers(0, 200, 16)], axis=1
    )
    eps = rng.standard_normal((16, 1))
    mean, std = np.array([0.0, 0.0, 0.0, 100.0]), np.array([0.7, 0.7, 4.0, 57.0])

    td3 = mlp([4, 64, 64, 1], nn.ReLU)
    linear = mlp([4, 32, 1], nn.Tanh)
    sac_trunk, sac_mu, sac_log_std = mlp([4, 64, 64], nn.ReLU), nn.Linear(64, 1), nn.Linear(64, 1)
    sac_trunk = nn.Sequential(*sac_trunk, nn.ReLU())
    ppo, ppo_log_std = mlp([4, 64, 64, 1], nn.Tanh), nn.Parameter(torch.tensor([-0.5]))
    with torch.no_grad():
        sac_log_std.weight.mul_(4.0)  # log-stds beyond the clamp on some states

    np.savez(os.path.join(OUT, "td3-actor.npz"), **arrays(td3.state_dict()),
             activation=np.array("relu"), action_squash=np.array("tanh"))
    np.savez(os.path.join(OUT, "linear-actor.npz"), **arrays(linear.state_dict()),
             activation=np.array("tanh"), action_squash=np.array("clip"),
             input_mean=mean, input_std=std)
    sac = {f"net.{k}": v for k, v in sac_trunk.state_dict().items()}
    sac.update({f"net.4.{k}": v for k, v in sac_mu.state_dict().items()})
    sac.update({f"log_std.{k}": v for k, v in sac_log_std.state_dict().items()})
    np.savez(os.path.join(OUT, "sac-actor.npz"), **arrays(sac),
             activation=np.array("relu"), action_squash=np.array("tanh"),
             log_std_min=np.array(-20.0), log_std_max=np.array(2.0))
    np.savez(os.path.join(OUT, "ppo-actor.npz"), **arrays(ppo.state_dict()),
             log_std=ppo_log_std.detach().numpy().astype(np.float32),
             activation=np.array("tanh"), action_squash=np.array("clip"))

    def actions(dtype):
        # The saved float32 weights, evaluated in `dtype`.
        def load(module):
            m = module.to(torch.float64) if dtype == torch.float64 else module
            return m
        s = torch.tensor(states, dtype=dtype)
        e = torch.tensor(eps, dtype=dtype)
        norm = (s - torch.tensor(mean, dtype=dtype)) / torch.tensor(std, dtype=dtype)
        with torch.no_grad():
            out = {
                "td3": MAX_ACTION * torch.tanh(load(td3)(s)),
                "linear": torch.clamp(load(linear)(norm), -MAX_ACTION, MAX_ACTION),
            }
            h = load(sac_trunk)(s)
            ls = torch.clamp(load(sac_log_std)(h), -20.0, 2.0)
            out["sac"] = MAX_ACTION * torch.tanh(load(sac_mu)(h) + torch.exp(ls) * e)
            ls = ppo_log_std.detach().to(dtype)
            out["ppo"] = torch.clamp(load(ppo)(s) + torch.exp(ls) * e, -MAX_ACTION, MAX_ACTION)
        return {k: v.numpy().astype(np.float64).tolist() for k, v in out.items()}

    # float32 first: `.to(float64)` converts the modules in place.
    f32 = actions(torch.float32)
    f64 = actions(torch.float64)
    with open(os.path.join(OUT, "actor-actions.json"), "w") as f:
        json.dump({"torch": torch.__version__, "states": states.tolist(), "eps": eps.tolist(),
                   "float32": f32, "float64": f64}, f)
        f.write("\n")


if __name__ == "__main__":
    main()

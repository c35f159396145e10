#!/usr/bin/env python3
"""The benchmark's Gymnasium tasks (classic control and MuJoCo), each a log of a noisy
behavior policy, four candidates a user would hold, and their exact true values:

    python3 benchmarks/tasks_gym.py TASK OUT_DIR        # needs gymnasium, mujoco, numpy

writes OUT_DIR as common.write_task describes. The log's episodes start from
`env.reset(seed=SEED * 100000 + i)`; a candidate's true value is the mean over the log's
episodes of its discounted return (gamma 0.99) from that same reset, which is the
logged first state (checked), to the task's time limit: exact for the deterministic
candidates (dynamics and candidates are deterministic), and for an epsilon-greedy one the
mean of 10 rollouts per state from seeded streams. Nothing here is random beyond the
seeds: the same command writes the same files. The tasks are described in
benchmarks/README.md.
"""

import math
import os
import random
import sys

import gymnasium as gym
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import GAMMA, act, eps_greedy_prob, greedy_action, true_values, widened_bounds, write_task  # noqa: E402

SEED = 1


def program(controller, **params):
    return {"kind": "program", "controller": controller, "params": params}


def actor(w, squash, b=None):
    w = [list(map(float, row)) for row in np.asarray(w)]
    return {"kind": "actor", "weight": w, "bias": [0.0] * len(w) if b is None else list(b), "squash": squash}


def greedy(w, epsilon):
    return {"kind": "greedy", "weight": [list(map(float, r)) for r in w], "bias": [0.0] * len(w), "epsilon": epsilon}


def noisy(c, sd, low, high):
    """The behavior: candidate `c`'s action plus Gaussian noise of `sd`, clipped."""
    def behave(o, rng):
        a = act(c, o, rng, low, high)
        return [max(lo, min(hi, x + rng.gauss(0.0, sd))) for x, lo, hi in zip(a, low, high)]
    return behave


def eps_greedy(c):
    return lambda o, rng: act(c, o, rng)


def greedy_propensity(c):
    """The probability greedy candidate `c` (with its epsilon) takes `a` at `s`."""
    k = len(c["weight"])
    return lambda s, a: eps_greedy_prob(greedy_action(c, s), c["epsilon"], k, a)


def lqr_double_pendulum():
    """Discrete LQR at the upright for InvertedDoublePendulum-v5, by central finite
    differences of one env step (5 physics steps) at rest; state (x, q1, q2, x', q1', q2'),
    Q = diag(1, 10, 10, 1, 1, 1), R = 1. Returns K (u = -K state)."""
    import mujoco

    env = gym.make("InvertedDoublePendulum-v5")
    env.reset(seed=0)
    m, d = env.unwrapped.model, env.unwrapped.data
    nv, nu, skip = m.nv, m.nu, env.unwrapped.frame_skip

    def step(x, u):
        d.qpos[:], d.qvel[:], d.ctrl[:] = x[:nv], x[nv:], u
        for _ in range(skip):
            mujoco.mj_step(m, d)
        return np.concatenate([d.qpos, d.qvel])

    x0, u0, e = np.zeros(2 * nv), np.zeros(nu), 1e-5
    eye_x, eye_u = np.eye(2 * nv), np.eye(nu)
    a = np.stack([(step(x0 + e * eye_x[i], u0) - step(x0 - e * eye_x[i], u0)) / (2 * e) for i in range(2 * nv)], 1)
    b = np.stack([(step(x0, u0 + e * eye_u[i]) - step(x0, u0 - e * eye_u[i])) / (2 * e) for i in range(nu)], 1)
    q, r, p = np.diag([1.0, 10, 10, 1, 1, 1]), np.eye(nu), np.diag([1.0, 10, 10, 1, 1, 1])
    for _ in range(5000):
        k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p = q + a.T @ p @ (a - b @ k)
    return k[0]


def idp_actor(k, scale):
    """u = -scale K (x, sin q1, sin q2, x', q1', q2') on the observation (x, sin q1, sin q2,
    cos q1, cos q2, x', q1', q2', constraint): the small-angle LQR law, clipped."""
    w = np.zeros((1, 9))
    w[0, [0, 1, 2, 5, 6, 7]] = -scale * np.asarray(k)
    return actor(w, "clip")


def hopper_actor(kp, kd, kt):
    """tanh(-kp q - kd q' + kt torso angle) on the three joints (observation 2..4 are
    the joint angles, 8..10 their velocities, 1 the torso's angle)."""
    w = np.zeros((3, 11))
    for j in range(3):
        w[j, 2 + j], w[j, 8 + j], w[j, 1] = -kp, -kd, kt
    return actor(w, "tanh")


def cheetah_matrix(seed, scale):
    return np.random.default_rng(seed).normal(size=(6, 17)) * 0.3 * scale


def tasks():
    k = None
    box1 = ([-1.0], [1.0])
    return {
        "reacher": dict(
            env="Reacher-v5", episodes=400, box=([-1.0, -1.0], [1.0, 1.0]), time_feature=False,
            kind="MuJoCo, 10 features, 2 torques, 50-step limit, no termination",
            behavior=lambda low, high: noisy(program("reacher_pd", kp=10.0, kd=0.05), 0.3, low, high),
            behavior_text="Jacobian-transpose PD law kp 10, kd 0.05, plus N(0, 0.3) torque noise",
            candidates={
                "pd-k1": program("reacher_pd", kp=1.0, kd=0.0),
                "pd-k5": program("reacher_pd", kp=5.0, kd=0.02),
                "pd-k20": program("reacher_pd", kp=20.0, kd=0.1),
                "pd-k80": program("reacher_pd", kp=80.0, kd=0.2),
            },
        ),
        "halfcheetah": dict(
            env="HalfCheetah-v5", episodes=60, box=([-1.0] * 6, [1.0] * 6), time_feature=False,
            kind="MuJoCo, 17 features, 6 torques, 1000-step limit, no termination",
            behavior=lambda low, high: noisy(actor(cheetah_matrix(0, 1.0), "tanh"), 0.3, low, high),
            behavior_text="linear tanh policy W0 (seeded normal, scale 0.3) plus N(0, 0.3) noise",
            candidates={
                "lin-w0": actor(cheetah_matrix(0, 1.0), "tanh"),
                "lin-w0-half": actor(cheetah_matrix(0, 0.5), "tanh"),
                "lin-w1": actor(cheetah_matrix(1, 1.0), "tanh"),
                "lin-w2-double": actor(cheetah_matrix(2, 2.0), "tanh"),
            },
        ),
        "hopper": dict(
            env="Hopper-v5", episodes=200, box=([-1.0] * 3, [1.0] * 3), time_feature=False,
            kind="MuJoCo, 11 features, 3 torques, 1000-step limit, terminates when unhealthy (learned)",
            behavior=lambda low, high: noisy(hopper_actor(1.0, 0.1, 1.0), 0.3, low, high),
            behavior_text="joint PD law kp 1, kd 0.1, torso gain 1, tanh, plus N(0, 0.3) noise",
            candidates={
                "pd-stand": hopper_actor(3.0, 0.3, 0.0),
                "zero": hopper_actor(0.0, 0.0, 0.0),
                "pd-lean": hopper_actor(3.0, 0.3, 1.5),
                "pd-lean-hard": hopper_actor(3.0, 0.3, 3.0),
            },
        ),
        "double-pendulum": dict(
            env="InvertedDoublePendulum-v5", episodes=100, box=box1, time_feature=False,
            kind="MuJoCo, 9 features, 1 force, 1000-step limit, terminates when the tip falls (learned)",
            lqr=True,
            behavior=lambda low, high: noisy(idp_actor(k_idp(), 0.8), 0.15, low, high),
            behavior_text="0.8 x the LQR law plus N(0, 0.15) noise",
            candidates=lambda: {
                "lqr": idp_actor(k_idp(), 1.0),
                "lqr-0.6": idp_actor(k_idp(), 0.6),
                "lqr-3": idp_actor(k_idp(), 3.0),
                "lqr-0.3": idp_actor(k_idp(), 0.3),
            },
        ),
        "pendulum": dict(
            env="Pendulum-v1", episodes=300, box=([-2.0], [2.0]), time_feature=True,
            kind="classic, 3 features + step, 1 torque, 200-step limit, no termination",
            behavior=lambda low, high: noisy(program("pendulum_swing", pump=2.0, kp=12.0, kd=2.5), 1.0, low, high),
            behavior_text="energy swing-up (pump 2) and PD balance, plus N(0, 1) torque noise",
            candidates={
                "swing-2": program("pendulum_swing", pump=2.0, kp=12.0, kd=2.5),
                "swing-1": program("pendulum_swing", pump=1.0, kp=12.0, kd=2.5),
                "swing-0.5": program("pendulum_swing", pump=0.5, kp=12.0, kd=2.5),
                "balance-only": program("pendulum_swing", pump=0.0, kp=12.0, kd=2.5),
            },
        ),
        "mountaincar": dict(
            env="MountainCarContinuous-v0", episodes=300, box=box1, time_feature=False,
            kind="classic, 2 features, 1 force, 999-step limit, terminates at the goal (learned, no time feature)",
            behavior=lambda low, high: noisy(program("mountaincar_push", force=0.8), 0.8, low, high),
            behavior_text="push with the velocity at 0.8, plus N(0, 0.8) noise",
            candidates={
                "push-1.0": program("mountaincar_push", force=1.0),
                "push-0.6": program("mountaincar_push", force=0.6),
                "push-0.4": program("mountaincar_push", force=0.4),
                "push-0.2": program("mountaincar_push", force=0.2),
            },
        ),
        "acrobot": dict(
            env="Acrobot-v1", episodes=300, box=None, time_feature=False,
            kind="classic, 6 features, 3 actions, 500-step limit, terminates at the goal (learned)",
            behavior=lambda low, high: eps_greedy(greedy(acro(1.0, -1.0), 0.3)),
            propensity=greedy_propensity(greedy(acro(1.0, -1.0), 0.3)),
            behavior_text="torque against joint 1's velocity and with joint 2's, 30% random actions",
            candidates={
                "j1j2-0": greedy(acro(1.0, -1.0), 0.0),
                "j1j2-25": greedy(acro(1.0, -1.0), 0.25),
                "j1j2-50": greedy(acro(1.0, -1.0), 0.5),
                "j1j2-80": greedy(acro(1.0, -1.0), 0.8),
            },
        ),
    }, k


def acro(a1, a2):
    """Acrobot's linear law over (cos1, sin1, cos2, sin2, w1, w2): score a1 w1 + a2 w2 for
    torque -1, its negative for +1, 0 for none."""
    return [[0, 0, 0, 0, a1, a2], [0, 0, 0, 0, 0, 0], [0, 0, 0, 0, -a1, -a2]]


_K_IDP = []


def k_idp():
    if not _K_IDP:
        _K_IDP.append(lqr_double_pendulum())
    return _K_IDP[0]


def rollout(env, c, seed, rng, low, high, time_feature, first):
    o, _ = env.reset(seed=seed)
    if list(map(float, o)) != first[:len(o)]:
        sys.exit(f"reset(seed={seed}) did not give the logged first state")
    ret, disc, steps = 0.0, 1.0, 0
    while True:
        s = list(map(float, o)) + ([float(steps)] if time_feature else [])
        a = act(c, s, rng, low, high)
        o, r, term, trunc, _ = env.step(a if isinstance(a, int) else np.asarray(a))
        ret += disc * float(r)
        disc *= GAMMA
        steps += 1
        if term or trunc:
            return ret, steps, o


def build(name, out):
    t = tasks()[0][name]
    env = gym.make(t["env"])
    horizon = env.spec.max_episode_steps
    low, high = t["box"] if t["box"] else (None, None)
    behave = t["behavior"](low, high)
    rng = random.Random(f"{SEED}/{name}/behavior")
    rows, firsts = [], []
    for i in range(t["episodes"]):
        o, _ = env.reset(seed=SEED * 100000 + i)
        s = list(map(float, o)) + ([0.0] if t["time_feature"] else [])
        firsts.append(s)
        for step in range(horizon):
            a = behave(s, rng)
            o2, r, term, trunc, _ = env.step(a if isinstance(a, int) else np.asarray(a))
            s2 = list(map(float, o2)) + ([float(step + 1)] if t["time_feature"] else [])
            # A float32 action space would change the logged action's bits: log what was sent.
            rows.append((s, a if isinstance(a, int) else [float(x) for x in a], float(r), s2, bool(term), bool(trunc)))
            s = s2
            if term or trunc:
                break
    fixed = {len(firsts[0]) - 1: (0.0, float(horizon))} if t["time_feature"] else None
    lower, upper = widened_bounds(rows, fixed=fixed)
    spec = {"name": name, "gamma": GAMMA, "horizon": horizon, "lower": lower, "upper": upper}
    if low is None:
        spec["n_actions"] = int(env.action_space.n)
    else:
        spec["action_low"], spec["action_high"] = low, high
    if t["time_feature"]:
        spec["time_feature"] = len(lower) - 1
    candidates = t["candidates"]() if callable(t["candidates"]) else t["candidates"]
    def run(c, i, first, rng):
        ret, steps, _ = rollout(env, c, SEED * 100000 + i, rng, low, high, t["time_feature"], first)
        return ret, steps

    truth = true_values(f"{SEED}/{name}", candidates, firsts, run)
    meta = {"name": name, "env": t["env"], "kind": t["kind"], "behavior": t["behavior_text"],
            "horizon": horizon, "time_feature": t["time_feature"],
            "candidates": {k: describe(v) for k, v in candidates.items()}}
    return write_task(out, meta, rows, spec, candidates, truth, t.get("propensity"))


def describe(c):
    if c["kind"] == "program":
        return f"program {c['controller']}({', '.join(f'{k}={v}' for k, v in c['params'].items())})"
    if c["kind"] == "actor":
        return f"linear actor ({c['squash']}), .npz"
    return f"linear greedy network, epsilon {c['epsilon']}"


def main():
    names = tasks()[0]
    if len(sys.argv) != 3 or sys.argv[1] not in names:
        sys.exit(__doc__ + "\ntasks: " + ", ".join(names))
    meta = build(sys.argv[1], sys.argv[2])
    print(f"{meta['name']}: {meta['episodes']} episodes, {meta['transitions']} transitions, "
          f"{meta['terminated']} terminated; truth " +
          ", ".join(f"{k} {v['value']:.3f} ({v['mean_steps']:.0f} steps)" for k, v in meta["truth"].items()))


if __name__ == "__main__":
    main()

"""The benchmark's hand-written controllers (standard library only), shared by the policy
program `serve.py` (what `ssw evaluate` queries) and the tasks' truth simulations (what
the true values are computed with), so both run the same function.

Each takes an observation (a list of floats) and keyword parameters, and returns the
action as a list of floats inside the task's box.
"""

import math


def clip(u, lo, hi):
    return max(lo, min(hi, u))


def reacher_pd(o, kp, kd):
    """Reacher-v5: a Jacobian-transpose PD law, torque = kp J^T (target - fingertip) - kd
    qdot, clipped to [-1, 1]. The observation is (cos q1, cos q2, sin q1, sin q2, target x,
    target y, q1', q2', fingertip - target x, y); links of 0.1 and 0.11."""
    c1, c2, s1, s2 = o[0], o[1], o[2], o[3]
    dx, dy = o[8], o[9]
    s12 = s1 * c2 + c1 * s2
    c12 = c1 * c2 - s1 * s2
    # J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]]; torque = kp J^T (-d).
    j11, j12 = -0.1 * s1 - 0.11 * s12, -0.11 * s12
    j21, j22 = 0.1 * c1 + 0.11 * c12, 0.11 * c12
    t1 = kp * (j11 * -dx + j21 * -dy) - kd * o[6]
    t2 = kp * (j12 * -dx + j22 * -dy) - kd * o[7]
    return [clip(t1, -1.0, 1.0), clip(t2, -1.0, 1.0)]


def pendulum_swing(o, pump, kp, kd):
    """Pendulum-v1: pump energy with torque +-pump until near the top (cos > 0.85), then
    balance by -kp theta - kd theta'; clipped to [-2, 2]. The observation is (cos, sin,
    theta', t)."""
    c, s, w = o[0], o[1], o[2]
    theta = math.atan2(s, c)
    if c > 0.85:
        u = -kp * theta - kd * w
    elif pump == 0.0:
        u = 0.0
    else:
        # theta'' = 15 sin(theta) + 3 u: the energy 0.5 w^2 + 15 cos(theta) is 15 upright.
        energy = 0.5 * w * w + 15.0 * c
        u = pump if (w >= 0) == (energy < 15.0) else -pump
    return [clip(u, -2.0, 2.0)]


def mountaincar_push(o, force):
    """MountainCarContinuous-v0: push with the velocity at `force` (of 1); from rest, push
    towards the far slope. The observation is (x, v)."""
    x, v = o[0], o[1]
    if abs(v) < 1e-4:
        return [-force if x > -0.55 else force]
    return [force if v > 0 else -force]


CONTROLLERS = {
    "reacher_pd": reacher_pd,
    "pendulum_swing": pendulum_swing,
    "mountaincar_push": mountaincar_push,
}


def act(name, params, o):
    return CONTROLLERS[name](o, **params)

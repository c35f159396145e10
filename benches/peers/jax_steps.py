"""JAX on the crate's bench workloads (see workloads.py), one thread: each step jitted,
and (`--scan`) 100 steps fused into one `lax.scan`, reported per step.

    taskset -c 0 python benches/peers/jax_steps.py --dtype f64
    taskset -c 0 python benches/peers/jax_steps.py --dtype f64 --scan

Adam is written out (bias-corrected, eps 1e-8), as in the crate, rather than taken from
an optimizer library.
"""

import os
import sys

os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import workloads as w  # noqa: E402

SCAN_STEPS = 100


def init(name, key, dtype):
    kind, inputs, hidden, outputs = w.NETS[name]

    def linear(key, i, o):
        z = jax.random.truncated_normal(key, -2.0, 2.0, (i, o), dtype)
        return {"w": z * jnp.sqrt(1.0 / i).astype(dtype) / 0.8796256610342398, "b": jnp.zeros(o, dtype)}

    keys = iter(jax.random.split(key, 16))
    if kind == "res":
        width, blocks = hidden
        return {
            "inp": linear(next(keys), inputs, width),
            "blocks": [(linear(next(keys), width, width), linear(next(keys), width, width)) for _ in range(blocks)],
            "out": linear(next(keys), width, outputs),
        }
    widths = (inputs,) + tuple(hidden)
    return {
        "hidden": [linear(next(keys), a, b) for a, b in zip(widths, widths[1:])],
        "out": linear(next(keys), widths[-1], outputs),
    }


def apply(p, x):
    aff = lambda l, h: h @ l["w"] + l["b"]  # noqa: E731
    if "blocks" in p:
        h = jax.nn.relu(aff(p["inp"], x))
        for a, b in p["blocks"]:
            h = jax.nn.relu(h + aff(b, jax.nn.relu(aff(a, h))))
        return aff(p["out"], h)
    h = x
    for layer in p["hidden"]:
        h = jax.nn.relu(aff(layer, h))
    return aff(p["out"], h)


def adam(params, grads, state, lr):
    m, v, t = state
    t = t + 1
    m = jax.tree.map(lambda m, g: 0.9 * m + 0.1 * g, m, grads)
    v = jax.tree.map(lambda v, g: 0.999 * v + 0.001 * g * g, v, grads)
    c1, c2 = 1 - 0.9**t, 1 - 0.999**t
    params = jax.tree.map(lambda p, m, v: p - lr * (m / c1) / (jnp.sqrt(v / c2) + 1e-8), params, m, v)
    return params, (m, v, t)


def adam_state(params):
    zeros = jax.tree.map(jnp.zeros_like, params)
    return (zeros, zeros, jnp.zeros((), params_dtype(params)))


def params_dtype(params):
    return jax.tree.leaves(params)[0].dtype


def huber(e):
    a = jnp.abs(e)
    return jnp.where(a <= 1.0, 0.5 * e * e, a - 0.5)


def make(name, dtype, key):
    """(step(carry, batch) -> carry, initial carry, batches)."""
    kind, inputs, _, outputs = w.NETS[name]
    k1, k2 = jax.random.split(key)
    params = init(name, k1, dtype)
    u = lambda k, *shape: jax.random.uniform(k, shape, dtype, -1.0, 1.0)  # noqa: E731
    ks = jax.random.split(k2, 4)
    if name in ("fqe_step", "dqn_step"):
        batches = (
            u(ks[0], w.POOL, w.BATCH, inputs),
            u(ks[1], w.POOL, w.BATCH, inputs),
            jax.random.randint(ks[2], (w.POOL, w.BATCH), 0, outputs),
            u(ks[3], w.POOL, w.BATCH),
        )
        is_dqn = name == "dqn_step"

        def step(carry, batch):
            p, target, st = carry
            s, s2, a, r = batch
            q2 = apply(target, s2)
            nxt = q2.max(axis=1) if is_dqn else jnp.take_along_axis(q2, a[:, None], 1)[:, 0]
            y = r + w.GAMMA * nxt

            def loss(p):
                q = jnp.take_along_axis(apply(p, s), a[:, None], 1)[:, 0]
                e = q - y
                return jnp.mean(huber(e)) if is_dqn else jnp.mean(e * e)

            g = jax.grad(loss)(p)
            p, st = adam(p, g, st, 1e-3)
            return (p, target, st)

        return step, (params, params, adam_state(params)), batches
    if name == "mbe_step":
        batches = (u(ks[0], w.POOL, w.BATCH, inputs), u(ks[1], w.POOL, w.BATCH, outputs))

        def step(carry, batch):
            p, st = carry
            x, y = batch
            g = jax.grad(lambda p: jnp.mean((apply(p, x) - y) ** 2))(p)
            p, st = adam(p, g, st, 5e-4)
            return (p, st)

        return step, (params, adam_state(params)), batches
    x = u(ks[0], w.FORWARD_ROWS, inputs)
    return None, (params, x), None


def main():
    argv = sys.argv[1:]
    scan = "--scan" in argv
    argv = [a for a in argv if a != "--scan"]
    dtype_name, only = w.parse_args(argv)
    if dtype_name == "f64":
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.float64 if dtype_name == "f64" else jnp.float32
    key = jax.random.PRNGKey(0)
    for name in only:
        step, carry, batches = make(name, dtype, key)
        if step is None:
            if scan:
                continue
            params, x = carry
            f = jax.jit(apply)

            def run(_):
                f(params, x).block_until_ready()

            w.report("jax-jit", jax.__version__, dtype_name, name, w.time_per_step(run))
            continue
        state = {"carry": carry}
        if scan:
            idx = jnp.arange(SCAN_STEPS) % w.POOL
            many = jax.jit(
                lambda c: jax.lax.scan(lambda c, i: (step(c, jax.tree.map(lambda b: b[i], batches)), None), c, idx)[0]
            )

            def run(_):
                state["carry"] = many(state["carry"])
                jax.block_until_ready(state["carry"])

            us = w.time_per_step(run) / SCAN_STEPS
            w.report("jax-scan", jax.__version__, dtype_name, name, us, f"{SCAN_STEPS} steps per lax.scan")
        else:
            one = jax.jit(step)
            pooled = [jax.tree.map(lambda b: b[i], batches) for i in range(w.POOL)]

            def run(i):
                state["carry"] = one(state["carry"], pooled[i])
                jax.block_until_ready(state["carry"])

            w.report("jax-jit", jax.__version__, dtype_name, name, w.time_per_step(run))


if __name__ == "__main__":
    main()

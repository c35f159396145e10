"""PyTorch on the crate's bench workloads (see workloads.py), one thread.

    taskset -c 0 python benches/peers/torch_steps.py --dtype f64
"""

import sys

import torch

import workloads as w

torch.set_num_threads(1)
torch.set_num_interop_threads(1)


class Residual(torch.nn.Module):
    def __init__(self, width):
        super().__init__()
        self.a = torch.nn.Linear(width, width)
        self.b = torch.nn.Linear(width, width)

    def forward(self, x):
        return torch.relu(x + self.b(torch.relu(self.a(x))))


def build(name):
    kind, inputs, hidden, outputs = w.NETS[name]
    layers = []
    if kind == "res":
        width, blocks = hidden
        layers += [torch.nn.Linear(inputs, width), torch.nn.ReLU()]
        layers += [Residual(width) for _ in range(blocks)]
        layers.append(torch.nn.Linear(width, outputs))
    else:
        width = inputs
        for h in hidden:
            layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
            width = h
        layers.append(torch.nn.Linear(width, outputs))
    return torch.nn.Sequential(*layers)


def pool(rows, cols, dtype):
    return [torch.rand(rows, cols, dtype=dtype) * 2 - 1 for _ in range(w.POOL)]


def q_step(name, dtype, max_target, loss_fn, lr):
    net = build(name).to(dtype)
    target = build(name).to(dtype)
    target.load_state_dict(net.state_dict())
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    inputs, n_act = w.NETS[name][1], w.NETS[name][3]
    s, s2 = pool(w.BATCH, inputs, dtype), pool(w.BATCH, inputs, dtype)
    acts = [torch.randint(0, n_act, (w.BATCH, 1)) for _ in range(w.POOL)]
    r = [torch.rand(w.BATCH, 1, dtype=dtype) * 2 - 1 for _ in range(w.POOL)]

    def step(i):
        with torch.no_grad():
            q2 = target(s2[i])
            nxt = q2.max(dim=1, keepdim=True).values if max_target else q2.gather(1, acts[i])
            y = r[i] + w.GAMMA * nxt
        opt.zero_grad(set_to_none=True)
        loss = loss_fn(net(s[i]).gather(1, acts[i]), y)
        loss.backward()
        opt.step()

    return step


def regression_step(name, dtype):
    net = build(name).to(dtype)
    opt = torch.optim.Adam(net.parameters(), lr=5e-4)
    inputs, outputs = w.NETS[name][1], w.NETS[name][3]
    xs, ys = pool(w.BATCH, inputs, dtype), pool(w.BATCH, outputs, dtype)

    def step(i):
        opt.zero_grad(set_to_none=True)
        loss = torch.nn.functional.mse_loss(net(xs[i]), ys[i])
        loss.backward()
        opt.step()

    return step


def forward(name, dtype):
    net = build(name).to(dtype)
    x = torch.rand(w.FORWARD_ROWS, w.NETS[name][1], dtype=dtype) * 2 - 1

    def step(_):
        with torch.no_grad():
            net(x)

    return step


def main():
    dtype_name, only = w.parse_args(sys.argv[1:])
    dtype = torch.float64 if dtype_name == "f64" else torch.float32
    torch.manual_seed(0)
    steps = {
        "fqe_step": lambda: q_step("fqe_step", dtype, False, torch.nn.functional.mse_loss, 1e-3),
        "mbe_step": lambda: regression_step("mbe_step", dtype),
        "mbe_forward": lambda: forward("mbe_forward", dtype),
        "dqn_step": lambda: q_step(
            "dqn_step", dtype, True, lambda a, b: torch.nn.functional.huber_loss(a, b, delta=1.0), 1e-3
        ),
    }
    for name in only:
        w.report("pytorch", torch.__version__, dtype_name, name, w.time_per_step(steps[name]()))


if __name__ == "__main__":
    main()

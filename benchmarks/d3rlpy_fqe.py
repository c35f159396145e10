#!/usr/bin/env python3
"""d3rlpy's continuous FQE on a benchmark task's log and candidates: the peer `ssw`'s FQE
is compared with (docs/benchmark.md). Not a test dependency; run in a virtual
environment with d3rlpy 2.8.1 and torch from PyPI (d3rlpy pins gymnasium 1.0, which its
FQE does not use, but imports gymnasium: 1.4 works):

    python3 -m venv /tmp/d3 && /tmp/d3/bin/pip install --no-deps d3rlpy==2.8.1
    /tmp/d3/bin/pip install torch numpy tqdm h5py click colorama dataclasses-json \\
        structlog scikit-learn gym==0.26.2 typing_extensions gymnasium==1.4.0
    /tmp/d3/bin/python benchmarks/d3rlpy_fqe.py TASK_DIR [--steps 75000] [--seed 0]

TASK_DIR is a task directory `benchmarks/run.py` wrote (a box of actions). Settings are
ssw's FQE's (docs/method.md §6): a 50x50 ReLU network on min-max scaled observations,
Adam at 1e-3, batch 32, target network synced every 100 steps, gamma from the spec, and
`--steps` updates (no early stopping: d3rlpy has none). A time-limited episode keeps its
last transition (its final observation is appended, the episode not terminated), so
d3rlpy bootstraps through a cut as ssw's FQE does. Each candidate's value is the mean of
Q(s0, pi(s0)) over the log's first states. Writes TASK_DIR/d3rlpy-fqe.json (candidate to
value, with the settings and seconds).
"""

import json
import os
import shlex
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from controllers import act as controller_act  # noqa: E402

import d3rlpy  # noqa: E402
from d3rlpy.dataset import Episode, InfiniteBuffer, ReplayBuffer  # noqa: E402


def load_policies(task_dir, low, high):
    """Candidate name -> a function of raw states (n x d) to actions (n x k)."""
    out = {}
    for line in open(os.path.join(task_dir, "policies.txt")):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        kind, rest = line.split(" ", 1)
        name, target = rest.split("=", 1)
        if kind == "policy":
            z = np.load(os.path.join(task_dir, target))
            w, b, squash = z["0.weight"], z["0.bias"], str(z["action_squash"])

            def f(s, w=w, b=b, squash=squash):
                raw = s @ w.T + b
                if squash == "tanh":
                    return low + (np.tanh(raw) + 1.0) / 2.0 * (high - low)
                return np.clip(raw, low, high)
        else:
            words = shlex.split(target)
            controller = words[2]
            params = {k: float(v) for k, v in (a.split("=", 1) for a in words[3:])}

            def f(s, controller=controller, params=params):
                return np.array([controller_act(controller, params, list(row)) for row in s])
        out[name] = f
    return out


def episodes_of(log):
    obs, nxt, act, rew = log["observations"], log["next_observations"], log["actions"], log["rewards"]
    term, cut = log["terminals"], log["timeouts"]
    episodes, firsts, start = [], [], 0
    for i in range(len(rew)):
        if not (term[i] or cut[i] or i + 1 == len(rew)):
            continue
        o, a, r = obs[start:i + 1], act[start:i + 1], rew[start:i + 1]
        if not term[i]:
            # d3rlpy's picker reads the next observation from the next row: append the
            # final one (with a dummy action and reward that no transition uses as its own).
            o = np.vstack([o, nxt[i:i + 1]])
            a = np.vstack([a, a[-1:]])
            r = np.concatenate([r, [0.0]])
        episodes.append(Episode(observations=o.astype(np.float32), actions=a.astype(np.float32),
                                rewards=r.reshape(-1, 1).astype(np.float32), terminated=bool(term[i])))
        firsts.append(obs[start])
        start = i + 1
    return episodes, np.array(firsts)


class PolicyShim:
    """What d3rlpy's FQE asks of the evaluated algorithm: the action at a batch of
    next observations, which reach it scaled by the FQE's own observation scaler."""

    def __init__(self, policy, scaler):
        self.policy, self.scaler = policy, scaler

    def predict_best_action(self, x):
        raw = self.scaler.reverse_transform(x).detach().cpu().numpy().astype(np.float64)
        return torch.as_tensor(self.policy(raw), dtype=torch.float32, device=x.device)


class Algo:
    def __init__(self, impl):
        self.impl = impl


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    task_dir = sys.argv[1]
    steps = int(sys.argv[sys.argv.index("--steps") + 1]) if "--steps" in sys.argv else 75_000
    seed = int(sys.argv[sys.argv.index("--seed") + 1]) if "--seed" in sys.argv else 0
    torch.set_num_threads(1)
    spec = json.load(open(os.path.join(task_dir, "spec.json")))
    if "action_low" not in spec:
        sys.exit("d3rlpy_fqe.py: the task's actions are discrete; this script runs the continuous FQE")
    low, high = np.array(spec["action_low"]), np.array(spec["action_high"])
    log = np.load(os.path.join(task_dir, "log.npz"))
    episodes, firsts = episodes_of(log)
    dataset = ReplayBuffer(InfiniteBuffer(), episodes=episodes,
                           action_space=d3rlpy.constants.ActionSpace.CONTINUOUS, action_size=len(low))
    results = {}
    for name, policy in load_policies(task_dir, low, high).items():
        d3rlpy.seed(seed)
        scaler = d3rlpy.preprocessing.MinMaxObservationScaler()
        config = d3rlpy.ope.FQEConfig(
            learning_rate=1e-3, batch_size=32, gamma=spec["gamma"], target_update_interval=100,
            encoder_factory=d3rlpy.models.VectorEncoderFactory(hidden_units=[50, 50]),
            observation_scaler=scaler)
        # The scaler is fitted in place when the fit starts; the shim reads it then.
        fqe = d3rlpy.ope.FQE(algo=Algo(PolicyShim(policy, scaler)), config=config, device="cpu:0")
        start = time.time()
        fqe.fit(dataset, n_steps=steps, n_steps_per_epoch=steps, show_progress=False,
                save_interval=10 ** 9, experiment_name=None, with_timestamp=False,
                logger_adapter=d3rlpy.logging.NoopAdapterFactory())
        actions = policy(firsts)
        value = float(np.mean(fqe.predict_value(firsts.astype(np.float32), actions.astype(np.float32))))
        results[name] = {"value": value, "seconds": time.time() - start}
        print(f"{name}: d3rlpy FQE {value:.3f} ({results[name]['seconds']:.0f} s)", flush=True)
    with open(os.path.join(task_dir, "d3rlpy-fqe.json"), "w") as f:
        json.dump({"steps": steps, "seed": seed, "d3rlpy": d3rlpy.__version__, "torch": torch.__version__,
                   "values": results}, f, indent=2)


if __name__ == "__main__":
    main()

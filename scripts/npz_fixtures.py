#!/usr/bin/env python3
"""Writes the NumPy-archive fixtures of `ssw evaluate` from the README's Mountain Car
example, with the standard library only (no numpy needed; numpy reads what it writes):

- fixtures/evaluate/mountaincar-b1-log.npz: the b1 log (mountaincar-b1-log.csv) under
  D4RL's names: observations, next_observations, actions (int64), rewards, terminals,
  timeouts (bool); members stored, as numpy.savez writes them.
- fixtures/evaluate/mountaincar-b1-log-minari.npz: the same log under Minari's names in
  the episode layout (observations: each episode's states, then its final one), actions
  one-hot float32, flags uint8, members deflated (numpy.savez_compressed).
- fixtures/evaluate/mountaincar-e1-policy.npz: the e1 network (fixtures/policies/
  mountaincar/e1.json) as torch.nn.Sequential(Linear, ReLU, Linear, ReLU, Linear)
  .state_dict() names it (0.weight of shape out x in, 0.bias, 2.weight, ...), float64,
  with activation "relu" and the input bounds input_low / input_high.

Usage: python3 scripts/npz_fixtures.py [REPO_ROOT]
"""

import csv
import json
import os
import struct
import sys
import zipfile

FORMATS = {"<f8": "d", "<f4": "f", "<i8": "q", "|u1": "B", "|b1": "?"}


def npy(descr, shape, values, fortran=False):
    """The bytes of one .npy file (format 1.0) holding `values` (flat, in the storage
    order `fortran` says) of dtype `descr` and `shape`."""
    shape_text = "(" + "".join(f"{s}, " for s in shape)[:-2] + ("," if len(shape) == 1 else "") + ")"
    if descr.startswith("<U"):
        width = int(descr[2:])
        body = b"".join(v.ljust(width, "\0").encode("utf-32-le") for v in values)
    else:
        body = struct.pack("<" + FORMATS[descr] * len(values), *values)
    header = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (
        descr, "True" if fortran else "False", shape_text)
    pad = 64 - (10 + len(header) + 1) % 64
    header = header + " " * (pad % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin1") + body


def write_npz(path, members, compression):
    tmp = path + ".tmp"
    with zipfile.ZipFile(tmp, "w", compression=compression) as z:
        for name, data in members:
            # A fixed date: the same arrays give the same bytes.
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = compression
            z.writestr(info, data)
    os.replace(tmp, path)


def read_log(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], rows[1:]
    d = sum(1 for h in header if h.startswith("s") and h[1:].isdigit())
    out = []
    for r in rows:
        out.append({
            "episode": int(r[0]), "t": int(r[1]),
            "s": [float(x) for x in r[2:2 + d]], "a": int(r[2 + d]), "r": float(r[3 + d]),
            "next": [float(x) for x in r[4 + d:4 + 2 * d]], "done": r[4 + 2 * d] == "true",
        })
    return out, d


def log_fixtures(root):
    rows, d = read_log(os.path.join(root, "fixtures/evaluate/mountaincar-b1-log.csv"))
    n = len(rows)
    last = [i + 1 == n or rows[i + 1]["episode"] != rows[i]["episode"] for i in range(n)]
    terminals = [r["done"] for r in rows]
    timeouts = [last[i] and not rows[i]["done"] for i in range(n)]
    d4rl = [
        ("observations", npy("<f8", (n, d), [x for r in rows for x in r["s"]])),
        ("next_observations", npy("<f8", (n, d), [x for r in rows for x in r["next"]])),
        ("actions", npy("<i8", (n,), [r["a"] for r in rows])),
        ("rewards", npy("<f8", (n,), [r["r"] for r in rows])),
        ("terminals", npy("|b1", (n,), terminals)),
        ("timeouts", npy("|b1", (n,), timeouts)),
    ]
    write_npz(os.path.join(root, "fixtures/evaluate/mountaincar-b1-log.npz"), d4rl, zipfile.ZIP_STORED)
    observations = []
    for i, r in enumerate(rows):
        observations.extend(r["s"])
        if last[i]:
            observations.extend(r["next"])
    n_actions = 3
    one_hot = [1.0 if r["a"] == j else 0.0 for r in rows for j in range(n_actions)]
    minari = [
        ("observations", npy("<f8", (len(observations) // d, d), observations)),
        ("actions", npy("<f4", (n, n_actions), one_hot)),
        ("rewards", npy("<f8", (n,), [r["r"] for r in rows])),
        ("terminations", npy("|u1", (n,), [int(x) for x in terminals])),
        ("truncations", npy("|u1", (n,), [int(x) for x in timeouts])),
    ]
    write_npz(os.path.join(root, "fixtures/evaluate/mountaincar-b1-log-minari.npz"), minari,
              zipfile.ZIP_DEFLATED)


def policy_fixture(root):
    with open(os.path.join(root, "fixtures/policies/mountaincar/e1.json")) as f:
        policy = json.load(f)["policy"]
    shapes = policy["net"]["params"]["layout"]["shapes"]
    data = policy["net"]["params"]["data"]
    members, at, layer = [], 0, 0
    # ssw stores each weight `in x out` column-major: the same flat order as PyTorch's
    # `out x in` row-major weight. Biases are `1 x out`.
    for k in range(0, len(shapes), 2):
        (i, o), (_, ob) = shapes[k], shapes[k + 1]
        w, at = data[at:at + i * o], at + i * o
        b, at = data[at:at + ob], at + ob
        members.append((f"{layer}.weight", npy("<f8", (o, i), w)))
        members.append((f"{layer}.bias", npy("<f8", (ob,), b)))
        layer += 2  # Linear, ReLU, Linear, ...
    lo, hi = policy["scaler"]["lo"], policy["scaler"]["hi"]
    members += [
        ("activation", npy("<U4", (), ["relu"])),
        ("input_low", npy("<f8", (len(lo),), lo)),
        ("input_high", npy("<f8", (len(hi),), hi)),
    ]
    write_npz(os.path.join(root, "fixtures/evaluate/mountaincar-e1-policy.npz"), members,
              zipfile.ZIP_STORED)


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    log_fixtures(root)
    policy_fixture(root)


if __name__ == "__main__":
    main()

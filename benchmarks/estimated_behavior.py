#!/usr/bin/env python3
"""The importance-sampling family with the behavior estimated instead of given, on the
benchmark's discrete tasks (standard library only):

    python3 benchmarks/estimated_behavior.py OUT [--ssw BINARY] [--eval NAME]

For each of pole, springs and acrobot in OUT (a `run.py` output directory, its tasks
built and evaluated as `--eval NAME`, default `eval`), writes `log-estimated.npz`, the
task's log without its `behavior_prob` array, evaluates the candidates on it as `run.py`
does (`ssw evaluate ... --perturbation bootstrap`, so the propensities come from a
behavior model fitted to the log) into `eval-estimated/` (resumable: a finished one is
not run again), and prints per candidate each estimator's value with the log's
propensities and with the fitted model's, and each model's held-out fit.
"""

import json
import os
import subprocess
import sys
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
TASKS = ["pole", "springs", "acrobot"]
METHODS = ["is", "wis", "pdis", "wpdis", "dr", "wdr"]


def strip_propensities(src, dst):
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dst + ".partial", "w", zipfile.ZIP_STORED) as out:
        for name in z.namelist():
            if name != "behavior_prob.npy":
                out.writestr(name, z.read(name))
    os.replace(dst + ".partial", dst)


def evaluate(d, binary):
    if os.path.exists(os.path.join(d, "eval-estimated", "selection.json")):
        return
    strip_propensities(os.path.join(d, "log.npz"), os.path.join(d, "log-estimated.npz"))
    cmd = [binary, "evaluate", "--data", "log-estimated.npz", "--spec", "spec.json", "--policies",
           "policies.txt", "--truth", "truth.json", "--perturbation", "bootstrap", "--out", "eval-estimated"]
    with open(os.path.join(d, "eval-estimated.log"), "a") as log:
        subprocess.run(cmd, cwd=d, stdout=log, stderr=log, check=True)


def load(d, name):
    with open(os.path.join(d, name, "selection.json")) as f:
        selection = json.load(f)
    for p in selection["policies"]:
        with open(os.path.join(d, name, "policies", p["name"], "evaluation.json")) as f:
            p["importance"] = json.load(f).get("importance") or {}
    return selection


def cell(p, m):
    v, t = p["values"].get(m), p["truth"]
    return "—" if v is None else f"{v:.2f} ({100 * (v - t) / abs(t):+.0f}%)"


def main():
    args = sys.argv[1:]
    if not args or args[0].startswith("-"):
        sys.exit(__doc__)
    out = args[0]
    binary = args[args.index("--ssw") + 1] if "--ssw" in args else os.path.join(ROOT, "target", "release", "ssw")
    given = args[args.index("--eval") + 1] if "--eval" in args else "eval"
    print("| task | candidate | truth | ESS given / estimated | "
          + " | ".join(m.upper() + " given / estimated" for m in METHODS) + " |")
    print("|---|---|---|---|" + "---|" * len(METHODS))
    models = []
    for t in TASKS:
        d = os.path.join(out, t)
        evaluate(d, binary)
        g, e = load(d, given), load(d, "eval-estimated")
        for pg, pe in zip(g["policies"], e["policies"]):
            ess = [p["importance"].get("effective_sample_size") for p in (pg, pe)]
            ess = " / ".join("—" if x is None else f"{x:.1f}" for x in ess)
            print(f"| {t} | {pg['name']} | {pg['truth']:.2f} | {ess} | "
                  + " | ".join(f"{cell(pg, m)} / {cell(pe, m)}" for m in METHODS) + " |")
        b = e["policies"][0]["importance"].get("behavior_model")
        if b:
            models.append(f"{t}: held-out log-likelihood {b['val_log_likelihood']:.3f} per transition "
                          f"(state-independent {b['baseline_log_likelihood']:.3f}), calibration error "
                          f"{b['calibration_error']:.3f}")
    print()
    print("\n".join(models))


if __name__ == "__main__":
    main()

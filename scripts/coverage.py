#!/usr/bin/env python3
"""How often `ssw evaluate`'s value intervals cover the true values, measured over
independent logs (docs/selection.md). Standard library only:

    python3 scripts/coverage.py TASK ROOT [--logs 20] [--episodes 100] [--ssw BIN] [--report] [-- ARGS...]

For each log i = 1..LOGS it writes ROOT/TASK-i with scripts/candidate_tasks.py (seed i,
the same behavior policy and candidates; TASK is pole or reach), or, for a benchmark
task (`bench-pole`, `bench-reach`, `bench-springs`: benchmarks/README.md), with
benchmarks/tasks_classic.py at seed 1 + i (seed 1 is the benchmark's own log), runs

    BIN evaluate --data log.npz --spec spec.json --policies policies.txt \\
        --truth truth.json --perturbation bootstrap --out eval ARGS...

there (BIN defaults to target/release/ssw), and then reports, per method, the share of
(log, candidate) pairs whose interval holds the candidate's true value, the intervals'
mean width, the estimates' mean error and root mean squared error, and, over the logs,
the mean Spearman correlation and normalised regret@1 of each method's ranking; then the
same for the recommended value (RECOMMENDED: the pick method's value with its
`recommended_interval`, the pick method's interval widened to hold FQE's and MB's). It
resumes: a log whose evaluation is finished is read, not run again (an unfinished one
resumes where it stopped, as `ssw evaluate` does). The report goes to standard output and
ROOT/TASK-coverage.json. `--report` runs nothing and reports the logs finished so far.
An interval covers a true value up to a relative 1e-9 (rounding).
"""

import json
import math
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
METHODS = ["FQE", "MB", "AVG", "SSW", "PSSW", "OPERA", "RECOMMENDED"]
BENCH = {"bench-pole": "pole", "bench-reach": "reach", "bench-springs": "springs"}


def option(args, name, default):
    if name in args:
        return args[args.index(name) + 1]
    return default


def run_log(task, root, i, episodes, binary, extra):
    d = os.path.join(root, f"{task}-{i}")
    if not os.path.exists(os.path.join(d, "log.npz")):
        if task in BENCH:
            build = [os.path.join(HERE, "..", "benchmarks", "tasks_classic.py"), BENCH[task], d,
                     "--seed", str(1 + i), "--episodes", str(episodes)]
        else:
            build = [os.path.join(HERE, "candidate_tasks.py"), task, d,
                     "--seed", str(i), "--episodes", str(episodes)]
        subprocess.run([sys.executable] + build, check=True)
    selection = os.path.join(d, "eval", "selection.json")
    if not os.path.exists(selection):
        cmd = [binary, "evaluate", "--data", "log.npz", "--spec", "spec.json",
               "--policies", "policies.txt", "--truth", "truth.json",
               "--perturbation", "bootstrap", "--out", "eval"] + extra
        with open(os.path.join(d, "evaluate.log"), "a") as log:
            subprocess.run(cmd, cwd=d, check=True, stdout=log, stderr=log)
    with open(selection) as f:
        return json.load(f)


def covers(interval, truth):
    """Whether the interval holds the truth, up to rounding: a zero-width interval at a
    value both sides compute exactly (every rollout to the horizon at reward 1) differs
    from the truth's float in its last digits, summed in another order."""
    tol = 1e-9 * max(1.0, abs(truth))
    return interval[0] - tol <= truth <= interval[1] + tol


def value_and_interval(table, p, key):
    """A candidate's value and interval of method `key`; for "recommended", the pick
    method's value with the recommended interval."""
    if key == "recommended":
        pick = table.get("pick_method")
        return (p["values"].get(pick), p.get("recommended_interval")) if pick else (None, None)
    return p["values"].get(key), p["intervals"].get(key)


def report(tables, level):
    rows = {}
    for m in METHODS:
        key = m.lower()
        pairs = [value_and_interval(t, p, key) + (p["truth"],) for t in tables for p in t["policies"]]
        pairs = [(v, i, t) for v, i, t in pairs if v is not None and i is not None]
        if not pairs:
            continue
        cover = sum(1 for _, i, t in pairs if covers(i, t)) / len(pairs)
        width = sum(i[1] - i[0] for _, i, _ in pairs) / len(pairs)
        err = sum(v - t for v, _, t in pairs) / len(pairs)
        rmse = math.sqrt(sum((v - t) ** 2 for v, _, t in pairs) / len(pairs))
        metric_key = tables[0].get("pick_method") if key == "recommended" else key
        metrics = [t["metrics"][metric_key] for t in tables if metric_key in t.get("metrics", {})]
        mean = lambda xs: sum(xs) / len(xs) if xs else float("nan")  # noqa: E731
        rho = mean([x["spearman"]["value"] for x in metrics if x["spearman"]["value"] is not None])
        regret = mean([x["regret_at_1"]["value"] for x in metrics if x["regret_at_1"]["value"] is not None])
        rows[m] = {"pairs": len(pairs), "coverage": cover, "mean_width": width,
                   "mean_error": err, "rmse": rmse, "mean_spearman": rho, "mean_regret_at_1": regret}
    return rows


def by_candidate(tables, method="ssw"):
    """Per candidate: the mean of its true values over the logs (each log's first states
    give their own), the share of logs whose interval of `method` held its true value,
    the mean error and the mean width."""
    rows = {}
    for t in tables:
        for p in t["policies"]:
            v, i = value_and_interval(t, p, method)
            if i is None or v is None:
                continue
            r = rows.setdefault(p["name"], {"truth": 0.0, "logs": 0, "covered": 0,
                                            "error": 0.0, "width": 0.0})
            r["truth"] += p["truth"]
            r["logs"] += 1
            r["covered"] += covers(i, p["truth"])
            r["error"] += v - p["truth"]
            r["width"] += i[1] - i[0]
    for r in rows.values():
        r["truth"] /= r["logs"]
        r["coverage"] = r.pop("covered") / r["logs"]
        r["mean_error"] = r.pop("error") / r["logs"]
        r["mean_width"] = r.pop("width") / r["logs"]
    return rows


def main():
    args = sys.argv[1:]
    extra = []
    if "--" in args:
        extra = args[args.index("--") + 1:]
        args = args[:args.index("--")]
    if len(args) < 2 or args[0] not in ("pole", "reach", *BENCH):
        sys.exit(__doc__)
    task, root = args[0], args[1]
    logs = int(option(args, "--logs", 20))
    report_only = "--report" in args
    episodes = int(option(args, "--episodes", 100))
    binary = os.path.abspath(option(args, "--ssw", os.path.join(HERE, "..", "target", "release", "ssw")))
    os.makedirs(root, exist_ok=True)
    tables = []
    for i in range(1, logs + 1):
        if report_only:
            path = os.path.join(root, f"{task}-{i}", "eval", "selection.json")
            if not os.path.exists(path):
                continue
            with open(path) as f:
                tables.append(json.load(f))
            continue
        tables.append(run_log(task, root, i, episodes, binary, extra))
        print(f"{task} log {i}/{logs} done", file=sys.stderr, flush=True)
    logs = len(tables)
    level = tables[0].get("interval_level", 0.9)
    rows = report(tables, level)
    candidates = by_candidate(tables)
    recommended = by_candidate(tables, "recommended")
    out = {"task": task, "logs": logs, "episodes": episodes, "level": level,
           "evaluate_args": extra, "methods": rows, "ssw_by_candidate": candidates,
           "recommended_by_candidate": recommended}
    with open(os.path.join(root, f"{task}-coverage.json"), "w") as f:
        json.dump(out, f, indent=2)
    print(f"{task}: {logs} logs of {episodes} episodes, nominal {level:.0%} intervals")
    print("| method | pairs | coverage | mean width | mean error | RMSE | mean Spearman | mean regret@1 |")
    print("|---|---|---|---|---|---|---|---|")
    for m, r in rows.items():
        print(f"| {m} | {r['pairs']} | {r['coverage']:.0%} | {r['mean_width']:.3f} | {r['mean_error']:+.3f} "
              f"| {r['rmse']:.3f} | {r['mean_spearman']:.3f} | {r['mean_regret_at_1']:.3f} |")
    for title, table in (("SSW", candidates), ("The recommended value", recommended)):
        print(f"\n{title} by candidate (true value: the mean over the logs):")
        print("| candidate | true value | coverage | mean error | mean width |")
        print("|---|---|---|---|---|")
        for name, r in table.items():
            print(f"| {name} | {r['truth']:.3f} | {r['coverage']:.0%} | {r['mean_error']:+.3f} "
                  f"| {r['mean_width']:.3f} |")


if __name__ == "__main__":
    main()

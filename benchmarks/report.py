"""Writes the benchmark's report (docs/benchmark.md) from finished task directories
(standard library only). Every number comes from a task's `task.json` (what was logged,
the true values) and `eval/selection.json` (what `ssw evaluate` estimated).
"""

import json
import math
import os

METHODS = ["fqe", "mb", "avg", "ssw", "sswpr", "pssw", "opera", "bvft", "is", "wis", "pdis", "wpdis", "dr", "wdr",
           "avg_all", "opera_all", "d3rlpy-fqe"]
PEER = "d3rlpy-fqe"
WITHIN = 0.10


def load(out, task, eval_name):
    d = os.path.join(out, task)
    try:
        with open(os.path.join(d, "task.json")) as f:
            meta = json.load(f)
        with open(os.path.join(d, eval_name, "selection.json")) as f:
            selection = json.load(f)
    except (OSError, ValueError):
        return None
    timing = {}
    if os.path.exists(os.path.join(d, eval_name, "timing.json")):
        with open(os.path.join(d, eval_name, "timing.json")) as f:
            timing = json.load(f)
    peer = None
    if os.path.exists(os.path.join(d, "d3rlpy-fqe.json")):
        with open(os.path.join(d, "d3rlpy-fqe.json")) as f:
            peer = json.load(f)
        # The peer's values join the table as one more method (no interval).
        for p in selection["policies"]:
            p["values"][PEER] = peer["values"][p["name"]]["value"]
        selection.setdefault("metrics", {})[PEER] = dope_metrics(
            [p["values"][PEER] for p in selection["policies"]], [p["truth"] for p in selection["policies"]])
    # Each policy's diagnostic of its model rollouts' states (evaluation.json).
    for p in selection["policies"]:
        try:
            with open(os.path.join(d, eval_name, "policies", p["name"], "evaluation.json")) as f:
                p["rollout_states"] = json.load(f).get("rollout_states")
        except (OSError, ValueError):
            p["rollout_states"] = None
    return {"meta": meta, "selection": selection, "timing": timing, "peer": peer}


def ranks(xs):
    """Ranks from 1 (the lowest), ties sharing their mean rank."""
    order = sorted(range(len(xs)), key=lambda i: xs[i])
    r = [0.0] * len(xs)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and xs[order[j + 1]] == xs[order[i]]:
            j += 1
        for k in range(i, j + 1):
            r[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return r


def dope_metrics(values, truths):
    """DOPE's normalised absolute error, Spearman and regret@1, as `ssw evaluate
    --truth` computes them, for a method ssw does not run (the d3rlpy peer)."""
    span = max(truths) - min(truths)
    nae = sum(abs(v - t) for v, t in zip(values, truths)) / len(truths) / span
    rv, rt = ranks(values), ranks(truths)
    mv, mt = sum(rv) / len(rv), sum(rt) / len(rt)
    cov = sum((a - mv) * (b - mt) for a, b in zip(rv, rt))
    den = math.sqrt(sum((a - mv) ** 2 for a in rv) * sum((b - mt) ** 2 for b in rt))
    pick = max(range(len(values)), key=lambda i: values[i])
    return {"normalized_abs_error": {"value": nae}, "spearman": {"value": cov / den if den else None},
            "regret_at_1": {"value": (max(truths) - truths[pick]) / span}}


def covers(interval, truth):
    tol = 1e-9 * max(1.0, abs(truth))
    return interval[0] - tol <= truth <= interval[1] + tol


def task_rows(selection):
    """Per method: NAE, Spearman, regret@1, (within 10%, n), (covered, n with interval)."""
    rows = {}
    for m in METHODS:
        pairs = [(p["values"].get(m), (p.get("intervals") or {}).get(m), p["truth"]) for p in selection["policies"]]
        pairs = [x for x in pairs if x[0] is not None]
        if not pairs:
            continue
        metric = selection.get("metrics", {}).get(m, {})
        value = lambda k: (metric.get(k) or {}).get("value")  # noqa: E731
        within = sum(1 for v, _, t in pairs if abs(v - t) <= WITHIN * abs(t))
        with_interval = [(i, t) for _, i, t in pairs if i is not None]
        rows[m] = {
            "nae": value("normalized_abs_error"),
            "spearman": value("spearman"),
            "regret": value("regret_at_1"),
            "within": (within, len(pairs)),
            "covered": (sum(1 for i, t in with_interval if covers(i, t)), len(with_interval)),
        }
    return rows


def fmt(x, digits=3):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def share(pair):
    k, n = pair
    return "—" if n == 0 else f"{k}/{n}"


def totals(results):
    lines = ["| method | tasks | mean normalised abs error | mean Spearman | tasks with Spearman >= 0.8 "
             "| mean regret@1 | within 10% | 90% interval holds the truth |", "|---|---|---|---|---|---|---|---|"]
    for m in METHODS:
        rows = [r["rows"][m] for r in results if m in r["rows"]]
        if not rows:
            continue
        mean = lambda xs: sum(xs) / len(xs) if xs else None  # noqa: E731
        nae = mean([r["nae"] for r in rows if r["nae"] is not None])
        rho = [r["spearman"] for r in rows if r["spearman"] is not None]
        regret = mean([r["regret"] for r in rows if r["regret"] is not None])
        within = (sum(r["within"][0] for r in rows), sum(r["within"][1] for r in rows))
        covered = (sum(r["covered"][0] for r in rows), sum(r["covered"][1] for r in rows))
        good = sum(1 for x in rho if x >= 0.8)
        lines.append(f"| {m.upper()} | {len(rows)} | {fmt(nae)} | {fmt(mean(rho))} | {good}/{len(rho)} | {fmt(regret)} "
                     f"| {share(within)} ({100 * within[0] / max(within[1], 1):.0f}%) | {share(covered)} |")
    return lines


def task_table(result):
    lines = ["| method | normalised abs error | Spearman | regret@1 | within 10% | 90% interval holds |",
             "|---|---|---|---|---|---|"]
    for m, r in result["rows"].items():
        lines.append(f"| {m.upper()} | {fmt(r['nae'])} | {fmt(r['spearman'])} | {fmt(r['regret'])} "
                     f"| {share(r['within'])} | {share(r['covered'])} |")
    return lines


def candidate_table(result):
    methods = [m for m in METHODS if m in result["rows"]]
    lines = ["| candidate | form | truth | " + " | ".join(m.upper() for m in methods) + " |",
             "|---|---|---|" + "---|" * len(methods)]
    forms = result["meta"].get("candidates", {})
    for p in result["selection"]["policies"]:
        t = p["truth"]
        cells = []
        for m in methods:
            v = p["values"].get(m)
            cells.append("—" if v is None else f"{v:.3f} ({100 * (v - t) / abs(t):+.0f}%)" if t else f"{v:.3f}")
        lines.append(f"| {p['name']} | {forms.get(p['name'], '')} | {t:.3f} | " + " | ".join(cells) + " |")
    return lines


def off(value, truth):
    return abs(value - truth) > WITHIN * abs(truth)


def warning_tables(results):
    """The warnings as a classifier of wrong estimates: per kind how often it fired and,
    over the estimates it concerns, how many were more than 10% off (it was right) or
    within 10% (a false alarm); per method the recall (estimates more than 10% off that
    carry a warning concerning the method) and the false alarms (estimates within 10%
    that carry one). Read from each candidate's `warnings` in selection.json."""
    rows = [p for r in results for p in r["selection"]["policies"]]
    if not any("warnings" in p for p in rows):
        return ["(this run's selection.json names no warnings' methods)"]
    kinds = {}
    for p in rows:
        for w in p.get("warnings", []):
            k = kinds.setdefault(w["kind"], {"fired": 0, "right": 0, "wrong": 0})
            k["fired"] += 1
            for m in w["methods"]:
                if m in p["values"]:
                    k["right" if off(p["values"][m], p["truth"]) else "wrong"] += 1
    lines = ["| warning | fired on candidates | concerned estimates more than 10% off (right) "
             "| concerned estimates within 10% (false alarms) | precision |", "|---|---|---|---|---|"]
    for kind, k in sorted(kinds.items()):
        n = k["right"] + k["wrong"]
        precision = f"{100 * k['right'] / n:.0f}%" if n else "—"
        lines.append(f"| `{kind}` | {k['fired']} | {k['right']} | {k['wrong']} | {precision} |")
    if not kinds:
        lines.append("| (none fired) | 0 | 0 | 0 | — |")
    lines += ["", "| method | estimates more than 10% off | of those warned (recall) "
              "| estimates within 10% | of those warned (false alarms) |", "|---|---|---|---|---|"]
    for m in METHODS:
        if m == PEER:
            continue
        est = [(off(p["values"][m], p["truth"]), any(m in w["methods"] for w in p.get("warnings", [])))
               for p in rows if m in p["values"]]
        if not est:
            continue
        bad = [w for o, w in est if o]
        good = [w for o, w in est if not o]
        pct = lambda k, n: f"{k}/{n} ({100 * k / n:.0f}%)" if n else "—"  # noqa: E731
        lines.append(f"| {m.upper()} | {len(bad)} | {pct(sum(bad), len(bad))} | {len(good)} "
                     f"| {pct(sum(good), len(good))} |")
    return lines


STATE_SHARE = 0.10


def rollout_state_table(results):
    """Each candidate's share of model rollout states outside the log's states
    (`rollout_states` in evaluation.json), most outside first, beside its errors; then
    that share above 10% read as a warning concerning every method."""
    rows = [(r["task"], dict(p, pick=r["selection"].get("pick_method") or "opera"))
            for r in results for p in r["selection"]["policies"] if p.get("rollout_states")]
    if not rows:
        return ["(this run's evaluations hold no rollout_states)"]
    share = lambda s: s["outside"] / max(s["checked"], 1)  # noqa: E731
    rows.sort(key=lambda tp: -share(tp[1]["rollout_states"]))
    pct = lambda v, t: f"{100 * (v - t) / abs(t):+.0f}%" if v is not None else "—"  # noqa: E731
    lines = ["| task | candidate | rollout states outside | FQE off | MB off | SSW off | recommended off |",
             "|---|---|---|---|---|---|---|"]
    for task, p in rows:
        s, v, t = p["rollout_states"], p["values"], p["truth"]
        pick = v.get(p["pick"])
        lines.append(f"| {task} | {p['name']} | {100 * share(s):.1f}% of {s['checked']} "
                     f"| {pct(v.get('fqe'), t)} | {pct(v.get('mb'), t)} | {pct(v.get('ssw'), t)} | {pct(pick, t)} |")
    fired = [p for _, p in rows if share(p["rollout_states"]) > STATE_SHARE]
    est = [off(v, p["truth"]) for p in fired for m, v in p["values"].items() if m != PEER and v is not None]
    lines += ["", f"Read as a warning at more than {100 * STATE_SHARE:.0f}% outside, concerning every method: "
              f"it fires on {len(fired)} of {len(rows)} candidates; of the {len(est)} estimates it concerns, "
              f"{sum(est)} are more than 10% off and {len(est) - sum(est)} within 10%."]
    return lines


def recommended_table(results):
    """The recommended value per task: the pick method's value (`pick_method` in
    selection.json) with its recommended interval (the pick method's interval widened to
    hold FQE's and MB's), how often that interval holds the truth, and the warnings
    concerning the pick method as a classifier of its errors."""
    lines = ["| task | pick method | within 10% | recommended interval holds the truth "
             "| its own interval holds | wrong estimates warned (recall) | right ones warned (false alarms) |",
             "|---|---|---|---|---|---|---|"]
    total = {"within": [0, 0], "covered": [0, 0], "own": [0, 0], "recall": [0, 0], "false": [0, 0]}
    for r in results:
        sel = r["selection"]
        m = sel.get("pick_method")
        if m is None:
            continue
        row = {k: [0, 0] for k in total}
        for p in sel["policies"]:
            v, t = p["values"].get(m), p["truth"]
            if v is None:
                continue
            wrong = off(v, t)
            warned = any(m in w["methods"] for w in p.get("warnings", []))
            row["within"][0] += not wrong
            row["within"][1] += 1
            key = "recall" if wrong else "false"
            row[key][0] += warned
            row[key][1] += 1
            for name, interval in (("covered", p.get("recommended_interval")), ("own", p["intervals"].get(m))):
                if interval is not None:
                    row[name][0] += covers(interval, t)
                    row[name][1] += 1
        for k in total:
            total[k][0] += row[k][0]
            total[k][1] += row[k][1]
        lines.append(f"| {r['task']} | {m.upper()} | {share(row['within'])} | {share(row['covered'])} "
                     f"| {share(row['own'])} | {share(row['recall'])} | {share(row['false'])} |")
    lines.append(f"| **all** | | {share(total['within'])} | {share(total['covered'])} | {share(total['own'])} "
                 f"| {share(total['recall'])} | {share(total['false'])} |")
    return lines


def load_all(out, tasks, eval_name):
    results = []
    for task in tasks:
        r = load(out, task, eval_name)
        if r is not None:
            r["rows"] = task_rows(r["selection"])
            r["task"] = task
            results.append(r)
    return results


def other_totals(out, tasks, names):
    """The totals of other evaluations of the same tasks (another commit, other
    arguments), each headed by what ran it."""
    text = []
    for name in names:
        results = load_all(out, tasks, name)
        if not results:
            continue
        timing = results[0]["timing"]
        args = timing.get("command", [])
        args = args[args.index("eval") + 1:] if "eval" in args else args[args.index(name) + 1:] if name in args else []
        sources = sorted({built_from(r["timing"]) for r in results})
        text += [f"### `{name}`: ssw at {', '.join(sources)}" + (f", `{' '.join(args)}`" if args else ""),
                 "", f"{len(results)} tasks: {', '.join(r['task'] for r in results)}.", ""]
        text += totals(results) + [""]
    return text


def built_from(timing):
    """What an evaluation's binary was built from: the sources' commit when it ran (with
    `+changes` for uncommitted edits) and, where recorded, the binary's digest, which
    tells one build from another."""
    source = timing.get("source", "unknown")
    digest = timing.get("binary_sha256")
    return f"{source} (binary {digest[:8]})" if digest else source


def write_report(out, tasks, doc, machine, extra, eval_name="eval", others=()):
    results = load_all(out, tasks, eval_name)
    missing = [t for t in tasks if t not in {r["task"] for r in results}]
    wall = sum(r["timing"].get("evaluate_seconds", 0.0) for r in results)
    text = [
        "# Benchmark: tasks no estimator was tuned on",
        "",
        "Written by `python3 benchmarks/run.py` (the tasks, candidates and how the truths are",
        "computed: [benchmarks/README.md](../benchmarks/README.md)). Each task is one",
        "`ssw evaluate --policies policies.txt --truth truth.json --perturbation bootstrap`",
        "at the default budgets" + (f", plus `{' '.join(extra)}`" if extra else "") + ". A candidate is",
        f"*within 10%* when |estimate - truth| <= {WITHIN} |truth|; the normalised absolute error,",
        "Spearman and regret@1 are DOPE's (normalised by the range of the task's true values),",
        "as `selection.json` gives them; an interval is the method's nominal 90% interval.",
        "A candidate's row gives each estimate with (estimate - truth) / |truth| in brackets.",
        "BVFT selects a candidate Q-function and has no interval. D3RLPY-FQE, where present, is",
        "d3rlpy 2.8.1's continuous FQE with ssw's FQE settings, the peer, run on each continuous",
        "task's directory by `python benchmarks/d3rlpy_fqe.py DIR` in a virtual environment with",
        "d3rlpy and torch (its discrete FQE takes only deterministic policies, so not the",
        "epsilon-greedy candidates of pole and acrobot, and was not run). IS, WIS, PDIS, WPDIS,",
        "DR and WDR (docs/method.md §20) run where the log carries the behavior's propensities",
        "(`behavior_prob`) and the candidate has a probability of each logged action: on the",
        "discrete tasks (pole, springs, acrobot), whose behaviors are epsilon-greedy; the",
        "continuous tasks' candidates are deterministic, which have no density. A weighted one",
        "has no value where every episode's weight reaches 0 (the table counts the candidates",
        "that have one). AVG_ALL and OPERA_ALL are the mean and OPERA's weights over every value",
        "estimator (FQE, MB and the family), beside the family. What the numbers show,",
        "and why some tasks defeat every method: [benchmarks/README.md](../benchmarks/README.md#what-it-found).",
        "",
        f"Machine: {machine}. Evaluations took {wall / 60:.1f} min of wall time in all "
        f"({len(results)} of {len(tasks)} tasks finished" + (f"; missing: {', '.join(missing)}" if missing else "")
        + ").",
        "",
        "## Tasks",
        "",
        "| task | kind | log | behavior | evaluate wall time | ssw at |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        m = r["meta"]
        secs = r["timing"].get("evaluate_seconds")
        text.append(f"| {r['task']} | {m['kind']} | {m['episodes']} episodes, {m['transitions']} transitions, "
                    f"{m['terminated']} terminated | {m['behavior']} | {fmt(secs, 0)} s "
                    f"| {built_from(r['timing'])} |")
    text += ["", "## Totals over the tasks", ""] + totals(results)
    text += ["", "## The recommended value", "",
             "What `ssw evaluate` recommends: the pick method's value (OPERA by default where it",
             "runs, `--pick-method` to choose; docs/selection.md) with the recommended interval,",
             "the pick method's 90% interval widened to hold FQE's and MB's, and the warnings",
             "concerning the pick method:", ""] + recommended_table(results) + [
                 "", "The same over fresh logs of three of these tasks (pole, reach, springs; five logs",
                 "each, `python3 scripts/coverage.py bench-TASK DIR --logs 5`): "
                 "[selection.md](selection.md#coverage-on-the-benchmarks-tasks-over-fresh-logs)."]
    text += ["", "## The warnings as a classifier", "",
             "Does a warning concerning a method's estimate (its `methods`) say that the estimate",
             "is more than 10% off? Over every candidate of every task:", ""] + warning_tables(results)
    text += ["", "## The model rollouts' states against the log's", "",
             "`rollout_states` (docs/method.md §7): the share of the model rollouts' kept states",
             "farther from every logged state than 95% of the logged states lie from another",
             "episode's. A diagnostic, not a warning:", ""] + rollout_state_table(results)
    text += ["", "Earlier runs of the same tasks (other commits, other arguments, the warnings before",
             "their rework): [benchmark-history.md](benchmark-history.md)."]
    if others:
        text += ["", "## The same tasks under other settings", "",
                 "Each evaluation of the same logs and candidates, by the commit it ran and its",
                 "arguments beyond the defaults (`python3 benchmarks/run.py --eval NAME ...`).", ""]
        text += other_totals(out, tasks, others)
    text += ["", "## Per task", ""]
    for r in results:
        text += [f"### {r['task']}", ""] + task_table(r) + [""] + candidate_table(r) + [""]
    os.makedirs(os.path.dirname(os.path.abspath(doc)), exist_ok=True)
    with open(doc, "w") as f:
        f.write("\n".join(text).rstrip() + "\n")
    return results

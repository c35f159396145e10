#!/usr/bin/env python3
"""The benchmark: ten tasks no estimator was tuned on, each a log, four candidates of
known value and one multi-policy `ssw evaluate` at the default budgets with
`--perturbation bootstrap`; then docs/benchmark.md. Standard library only (it installs
Gymnasium and MuJoCo into its own virtual environment from PyPI):

    cargo build --release
    python3 benchmarks/run.py [--out DIR] [--tasks a,b,..] [--ssw BIN] [--doc FILE]
                              [--report] [--tiny] [-- EVALUATE_ARGS...]

- `--out` (default `benchmark-runs`): one directory per task (its log, spec, candidates,
  truth, `eval/` and `eval.log`, the evaluation's printout) and `venv/`.
- Resumable: a task whose files exist is not built again; one whose `eval/selection.json`
  exists is not evaluated again; an interrupted evaluation resumes as `ssw evaluate` does.
- `--report` runs nothing and writes the report from what is finished; `--help` prints
  this. A task that fails is named and the others go on; the command then exits
  non-zero, and running it again resumes.
- `--eval NAME` (default `eval`): the evaluations' directory inside each task, so a
  variant (another binary, other arguments after `--`) is evaluated on the same logs;
  `--also NAME` (repeatable) adds such a variant's totals to the report.
- `--tiny`: the test suite's run: the reach task on 20 episodes at tiny budgets (no
  Gymnasium), reported to `--doc` (required with it).
- Arguments after `--` go to every `ssw evaluate` (they change its budgets: the report
  records them).

The report gives per task and method the normalised absolute error, Spearman's rank
correlation and regret@1 (from `selection.json`, DOPE's definitions), the share of
candidates within 10% of the truth, the share whose 90% interval holds the truth, and
the totals; then every candidate's truth and estimates.
"""

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
from report import write_report  # noqa: E402

CLASSIC = ["pole", "reach", "springs"]
GYM = ["pendulum", "mountaincar", "acrobot", "reacher", "halfcheetah", "hopper", "double-pendulum"]
TASKS = CLASSIC + GYM
TINY_ARGS = ["--members", "2", "--fqe-steps", "300", "--mbe-steps", "300",
             "--reference", "30", "--bvft-transitions", "20"]


def option(args, name, default):
    if name in args:
        i = args.index(name)
        if i + 1 >= len(args):
            sys.exit(f"run.py: {name} needs a value")
        return args[i + 1]
    return default


def venv_python(out):
    """The virtual environment with Gymnasium and MuJoCo, made on first use."""
    venv = os.path.join(out, "venv")
    python = os.path.join(venv, "bin", "python")
    marker = os.path.join(venv, "installed.txt")
    requirements = os.path.join(HERE, "requirements.txt")
    with open(requirements) as f:
        wanted = f.read()
    if os.path.exists(marker) and open(marker).read() == wanted:
        return python
    print("installing Gymnasium and MuJoCo into", venv, flush=True)
    subprocess.run([sys.executable, "-m", "venv", venv], check=True)
    subprocess.run([python, "-m", "pip", "install", "-q", "-r", requirements], check=True)
    with open(marker, "w") as f:
        f.write(wanted)
    return python


def build(task, out, tiny):
    """Builds the task's directory unless it is there; writes into a temporary directory
    first so an interrupted build leaves nothing that looks finished."""
    d = os.path.join(out, task)
    if os.path.exists(os.path.join(d, "task.json")):
        return d, 0.0
    tmp = d + ".partial"
    if os.path.exists(tmp):
        subprocess.run(["rm", "-rf", tmp], check=True)
    if task in CLASSIC:
        cmd = [sys.executable, os.path.join(HERE, "tasks_classic.py"), task, tmp]
        cmd += ["--episodes", "20"] if tiny else []
    else:
        cmd = [venv_python(out), os.path.join(HERE, "tasks_gym.py"), task, tmp]
    start = time.time()
    subprocess.run(cmd, check=True)
    # The candidate list names its files relative to itself: the rename keeps them valid.
    os.rename(tmp, d)
    return d, time.time() - start


def evaluate(d, binary, extra, name):
    """One multi-policy evaluation of the task's candidates into `d/name`; returns its
    wall time (None when it was finished before, or failed)."""
    if os.path.exists(os.path.join(d, name, "selection.json")):
        return None
    cmd = [binary, "evaluate", "--data", "log.npz", "--spec", "spec.json", "--policies", "policies.txt",
           "--truth", "truth.json", "--perturbation", "bootstrap", "--out", name] + extra
    # The sources as the binary was built from them: before the run, which may outlast edits.
    source = source_state()
    start = time.time()
    with open(os.path.join(d, name + ".log"), "a") as log:
        log.write("$ " + " ".join(cmd) + "\n")
        log.flush()
        result = subprocess.run(cmd, cwd=d, stdout=log, stderr=log)
    wall = time.time() - start
    if result.returncode != 0:
        print(f"  evaluate failed (exit {result.returncode}); see {os.path.join(d, name + '.log')}", flush=True)
        return None
    with open(os.path.join(d, name, "timing.json"), "w") as f:
        json.dump({"evaluate_seconds": wall, "command": cmd, "source": source,
                   "binary_sha256": file_sha256(binary)}, f, indent=2)
    return wall


def file_sha256(path):
    """The SHA-256 of the file at `path` (found on PATH if it has no directory), which
    tells evaluations by one build from those by another."""
    found = path if os.path.dirname(path) else shutil.which(path)
    if not found or not os.path.exists(found):
        return None
    h = hashlib.sha256()
    with open(found, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def source_state():
    """The commit the `ssw` sources are at, marked `+changes` when src/ or Cargo.* differ
    from it (the binary is assumed built from the sources as they are)."""
    def git(*a):
        r = subprocess.run(["git", "-C", ROOT, *a], capture_output=True, text=True)
        return r.stdout.strip() if r.returncode == 0 else None
    commit = git("rev-parse", "--short", "HEAD")
    if commit is None:
        return "unknown"
    dirty = git("status", "--porcelain", "--", "src", "Cargo.toml", "Cargo.lock")
    return commit + (" +changes" if dirty else "")


def main():
    args = sys.argv[1:]
    extra = []
    if "--" in args:
        extra = args[args.index("--") + 1:]
        args = args[:args.index("--")]
    if "-h" in args or "--help" in args:
        print(__doc__)
        return
    valued = {"--out", "--ssw", "--doc", "--tasks", "--eval", "--also"}
    i = 0
    while i < len(args):
        if args[i] in valued:
            i += 2
        elif args[i] in ("--tiny", "--report"):
            i += 1
        else:
            sys.exit(f"run.py: unknown argument {args[i]!r} (arguments for ssw evaluate go after `--`; see --help)")
    tiny = "--tiny" in args
    eval_name = option(args, "--eval", "eval")
    out = os.path.abspath(option(args, "--out", "benchmark-runs"))
    binary = os.path.abspath(option(args, "--ssw", os.path.join(ROOT, "target", "release", "ssw")))
    doc = option(args, "--doc", None if tiny else os.path.join(ROOT, "docs", "benchmark.md"))
    if doc is None:
        sys.exit("run.py: --tiny needs --doc FILE (the report of a tiny run is no benchmark)")
    tasks = option(args, "--tasks", "reach" if tiny else ",".join(TASKS)).split(",")
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        sys.exit(f"run.py: unknown task(s) {', '.join(unknown)}; tasks: {', '.join(TASKS)}")
    extra = (TINY_ARGS if tiny else []) + extra
    if not os.path.exists(binary) and "--report" not in args:
        sys.exit(f"run.py: no ssw binary at {binary}: run `cargo build --release` or pass --ssw")
    os.makedirs(out, exist_ok=True)
    failed = []
    if "--report" not in args:
        for i, task in enumerate(tasks, 1):
            print(f"[{i}/{len(tasks)}] {task}: building", flush=True)
            try:
                d, _ = build(task, out, tiny)
            except subprocess.CalledProcessError as e:
                print(f"  building {task} failed (exit {e.returncode}); the others go on", flush=True)
                failed.append(task)
                continue
            print(f"[{i}/{len(tasks)}] {task}: evaluating", flush=True)
            wall = evaluate(d, binary, extra, eval_name)
            if wall is not None:
                print(f"[{i}/{len(tasks)}] {task}: evaluated in {wall:.0f} s", flush=True)
            elif not os.path.exists(os.path.join(d, eval_name, "selection.json")):
                failed.append(task)
    others = [args[i + 1] for i, a in enumerate(args) if a == "--also" and i + 1 < len(args)]
    write_report(out, tasks, doc, machine(), extra, eval_name, others)
    print("wrote", doc)
    if failed:
        sys.exit(f"run.py: {', '.join(failed)} did not finish; the same command resumes them")


def machine():
    model, avx512 = "unknown", False
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name") and model == "unknown":
                    model = line.split(":", 1)[1].strip()
                if line.startswith("flags"):
                    avx512 = avx512 or " avx512f" in line
    except OSError:
        pass
    return f"{model} ({'with' if avx512 else 'without'} AVX-512), {os.cpu_count()} cores, {platform.system()}"


if __name__ == "__main__":
    main()

"""The Python package against the command line: the shipped Mountain Car and Pendulum
examples evaluated with Python callables give exactly the CLI's numbers; arrays give
what their file gives; a failing callable raises naming the policy and the batch, keeps
the others' evaluations and resumes; bad options are ValueErrors naming them; combine is
`ssw combine`. Tiny budgets: these check the plumbing, not accuracy."""

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import ssw

ROOT = Path(__file__).resolve().parents[2]
FIX = ROOT / "fixtures"
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(FIX / "evaluate" / "pendulum"))
import policy as pendulum  # noqa: E402
import policy_server  # noqa: E402

MC_LOG = FIX / "evaluate/mountaincar-b1-log.csv"
MC_SPEC = FIX / "evaluate/mountaincar-spec.json"
E1 = FIX / "policies/mountaincar/e1.json"
PEND = FIX / "evaluate/pendulum"
TINY = {"members": 3, "fqe_steps": 600, "mbe_steps": 300, "bvft_transitions": 40,
        "reference": 100, "seed": 3}


def ssw_command():
    """The command line: `SSW_CLI` (scripts/test-python.sh points it at the binary
    `cargo test` built), else through `cargo run`."""
    cli_path = os.environ.get("SSW_CLI")
    return [cli_path] if cli_path else ["cargo", "run", "--quiet", "--"]


def cli(*args, out):
    """`ssw ARGS --out OUT` with the tiny budgets, OUT's evaluation.json as a dict."""
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
    cmd = [*ssw_command(), *map(str, args), *flags, "--out", str(out)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return json.loads((out / "evaluation.json").read_text())


def e1_callable():
    """The e1 network as a NumPy function of a batch of states, each output summed over
    the inputs in order, as the library's forward pass sums (so ties break alike)."""
    layers, lo, hi, _ = policy_server.load(E1)
    lo, hi = np.array(lo), np.array(hi)

    def act(states):
        x = 2.0 * (states - lo) / (hi - lo) - 1.0
        for layer in layers:
            if layer[0] == "relu":
                x = np.maximum(x, 0.0)
                continue
            w = np.array(layer[1]).T  # inputs x outputs
            acc = x[:, :1] * w[0]
            for i in range(1, w.shape[0]):
                acc = acc + x[:, i:i + 1] * w[i]
            x = acc + np.array(layer[2])
        return x.argmax(axis=1)

    return act


def same_numbers(py, cli_eval):
    assert py["value"] == cli_eval["value"]
    assert py.get("value_intervals") == cli_eval.get("value_intervals")
    assert [q["estimates"] for q in py["initial"]] == [q["estimates"] for q in cli_eval["initial"]]
    assert [w["kind"] for w in py["warnings"]] == [w["kind"] for w in cli_eval["warnings"]]


def test_mountain_car_with_a_callable_gives_the_clis_numbers(tmp_path):
    want = cli("evaluate", "--data", MC_LOG, "--spec", MC_SPEC, "--policy", E1,
               "--perturbation", "bootstrap", out=tmp_path / "cli")
    got = ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"e1": e1_callable()},
                       perturbation="bootstrap", progress=False, **TINY)
    same_numbers(got.evaluations["e1"], want)
    assert set(got.intervals["e1"]) >= {"fqe", "mb", "ssw", "opera"}
    assert got.selection["policies"][0]["name"] == "e1"
    # The same log as arrays by D4RL's names gives what its archive gives.
    arrays = dict(np.load(FIX / "evaluate/mountaincar-b1-log.npz"))
    from_arrays = ssw.evaluate(arrays, json.loads(MC_SPEC.read_text()), {"e1": str(E1)},
                               progress=False, **TINY)
    from_file = ssw.evaluate(str(FIX / "evaluate/mountaincar-b1-log.npz"), str(MC_SPEC),
                             {"e1": str(E1)}, progress=False, **TINY)
    assert from_arrays.values == from_file.values


def test_minari_episodes_read_as_the_minari_archive():
    flat = dict(np.load(FIX / "evaluate/mountaincar-b1-log-minari.npz"))
    ends = np.flatnonzero(flat["terminations"] | flat["truncations"]) + 1
    episodes, start = [], 0
    for i, end in enumerate(ends):
        # Episode i's observations are its steps' and its final one: i rows further on.
        episodes.append({
            "observations": flat["observations"][start + i:end + i + 1],
            **{k: flat[k][start:end] for k in ("actions", "rewards", "terminations", "truncations")},
        })
        start = end
    got = ssw.evaluate(episodes, str(MC_SPEC), {"e1": str(E1)}, progress=False, **TINY)
    want = ssw.evaluate(str(FIX / "evaluate/mountaincar-b1-log-minari.npz"), str(MC_SPEC),
                        {"e1": str(E1)}, progress=False, **TINY)
    assert got.values == want.values


def torque(states):
    return np.array([[pendulum.torque(c, s, w)] for c, s, w, _ in states.tolist()])


def noisy_torque(states, seeds):
    """The program's `--noise 0.3`: each state's draw from its own seed."""
    out = []
    for (c, s, w, _), seed in zip(states.tolist(), seeds.tolist()):
        u = pendulum.torque(c, s, w) + random.Random(seed).gauss(0.0, 0.3)
        out.append([max(-2.0, min(2.0, u))])
    return np.array(out)


@pytest.mark.parametrize("callable_, flags", [(torque, ""), (noisy_torque, " --noise 0.3")])
def test_pendulum_with_a_callable_gives_the_programs_numbers(tmp_path, callable_, flags):
    command = f"{sys.executable} {PEND / 'policy.py'}{flags}"
    want = cli("evaluate", "--data", PEND / "log.csv", "--spec", PEND / "spec.json",
               "--policy-command", command, out=tmp_path / "cli")
    got = ssw.evaluate(str(PEND / "log.csv"), str(PEND / "spec.json"), {"c": callable_},
                       progress=False, **TINY)
    same_numbers(got.evaluations["c"], want)


def test_a_box_callable_may_answer_a_flat_integer_array():
    # Whole torques as integers, one action dimension: the box's values, not action indices.
    def whole(states):
        return np.rint(torque(states)[:, 0]).astype(np.int64)

    got = ssw.evaluate(str(PEND / "log.csv"), str(PEND / "spec.json"),
                       {"int": whole, "float": lambda s: np.rint(torque(s))},
                       progress=False, **TINY)
    # Before, the flat integers were read as discrete actions and the run refused.
    assert got.values["int"] == got.values["float"]


def test_a_failing_callable_raises_naming_the_policy_and_the_batch_and_resumes(tmp_path):
    good = e1_callable()
    calls = {"n": 0}

    def flaky(states):
        calls["n"] += 1
        if calls["n"] == 3:
            raise ZeroDivisionError("the model broke")
        return good(states)

    out = tmp_path / "run"
    with pytest.raises(RuntimeError) as err:
        ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"good": good, "bad": flaky}, out=out,
                     progress=False, **TINY)
    text = str(err.value)
    assert 'policy "bad", batch 3' in text and "ZeroDivisionError" in text, text
    assert (out / "policies/good/evaluation.json").exists()
    assert not (out / "policies/bad/evaluation.json").exists()
    # Fixed, the same run evaluates only the failed policy.
    calls["n"] = 100
    again = ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"good": good, "bad": flaky}, out=out,
                         progress=False, **TINY)
    assert again.values["bad"] == again.values["good"]
    assert (out / "selection.json").exists()
    assert again.to_dict()["selection"] == json.loads((out / "selection.json").read_text())


def test_a_callable_answering_wrongly_is_an_error_naming_the_batch():
    with pytest.raises(RuntimeError, match=r'policy "w", batch 1: action 7 for state 0') as err:
        ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"w": lambda s: np.full(len(s), 7)},
                     progress=False, **TINY)
    # Without out= the run's directory was temporary: the message does not send the user
    # to it.
    assert "ssw-run-" not in str(err.value) and "pass out=" in str(err.value), err.value


def test_bad_options_and_inputs_are_value_errors_naming_them():
    with pytest.raises(ValueError, match="membres"):
        ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"e1": str(E1)}, membres=3)
    with pytest.raises(ValueError, match="members"):
        ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"e1": str(E1)}, members=1)
    with pytest.raises(ValueError, match="observation"):
        ssw.evaluate({"observation": np.zeros((3, 2))}, str(MC_SPEC), {"e1": str(E1)})
    with pytest.raises(ValueError, match="spec"):
        ssw.evaluate(str(MC_LOG), {"gamma": 2.0}, {"e1": str(E1)}, progress=False)


def test_combine_is_ssw_combine():
    doc = (FIX / "combine-example.json").read_text()
    want = subprocess.run([*ssw_command(), "combine", str(FIX / "combine-example.json")],
                          cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert ssw.combine(json.loads(doc)) == json.loads(want)
    assert ssw.combine(doc, rule="avg")["rule"] == "avg"
    with pytest.raises(ValueError, match="rule"):
        ssw.combine(doc, rule="median")
    assert math.isfinite(ssw.combine(doc)["estimate"][0])


def sigint():
    """Ctrl-C as the terminal sends it: SIGINT to this process."""
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.3)  # the run's watcher sees it within 50 ms


def raise_interrupt():
    raise KeyboardInterrupt


@pytest.mark.parametrize("interrupt", [sigint, raise_interrupt])
def test_ctrl_c_stops_the_run_keeping_what_was_written(tmp_path, interrupt):
    good = e1_callable()
    calls = {"n": 0}

    def interrupted(states):
        calls["n"] += 1
        if calls["n"] == 2:
            interrupt()
        return good(states)

    out = tmp_path / "run"
    policies = {"first": good, "second": interrupted, "third": good}
    # Python's own SIGINT handler (a shell that starts pytest in the background leaves
    # SIGINT ignored, and then Python installs none).
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            ssw.evaluate(str(MC_LOG), str(MC_SPEC), policies, out=out, progress=False, **TINY)
    finally:
        signal.signal(signal.SIGINT, before)
    assert (out / "policies/first/evaluation.json").exists()
    # Stopped there: the third policy was not evaluated, and no selection was written.
    assert not (out / "policies/third/evaluation.json").exists()
    assert not (out / "selection.json").exists()
    calls["n"] = 100
    again = ssw.evaluate(str(MC_LOG), str(MC_SPEC), policies, out=out, progress=False, **TINY)
    assert again.values["first"] == again.values["second"] == again.values["third"]


def test_progress_goes_to_standard_error_unless_silenced(capfd):
    ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"e1": str(E1)}, progress=True, **TINY)
    shown = capfd.readouterr()
    assert "FQE fits" in shown.err and shown.out == ""
    ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"e1": str(E1)}, progress=False, **TINY)
    assert capfd.readouterr().err == ""


def test_the_result_prints_the_clis_table_and_recommends_as_it_does(tmp_path):
    got = ssw.evaluate(str(MC_LOG), str(MC_SPEC), {"a": str(E1), "b": e1_callable()},
                       perturbation="bootstrap", out=tmp_path / "run", progress=False, **TINY)
    table = json.loads((tmp_path / "run/selection.json").read_text())
    assert got.selection == table
    assert str(got).startswith("policy") and "OPERA" in str(got)
    rec = got.recommended["a"]
    assert rec["method"] == table["pick_method"] == "opera"
    assert rec["value"] == got.values["a"]["opera"]
    lo, hi = rec["interval"]
    assert lo <= got.values["a"]["opera"] <= hi
    rows = got.rows()
    assert {"policy": "a", "method": "fqe", "value": got.values["a"]["fqe"],
            "lo": got.intervals["a"]["fqe"][0], "hi": got.intervals["a"]["fqe"][1]} in rows

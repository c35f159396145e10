"""ssw: offline policy evaluation with soft stability weighting, from Python.

``ssw.evaluate(data, spec, policies, **options)`` evaluates candidate policies on a
logged data set, exactly as ``ssw evaluate`` does (the same library runs underneath):
FQE and model-based ensembles, SSW, SSWPR, PSSW, OPERA, BVFT and the importance-sampling
family, each policy's value with an interval and its warnings, and the selection table.
``ssw.combine(document)`` is ``ssw combine``. See docs/python.md.
"""

from __future__ import annotations

import hashlib
import inspect
import io
import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from . import _ssw

__all__ = ["evaluate", "combine", "Evaluations"]

# A log's arrays by D4RL's names (and Minari's flag names), and the behavior's
# propensities where the log has them.
_ARRAYS = (
    "observations",
    "actions",
    "rewards",
    "terminals",
    "timeouts",
    "terminations",
    "truncations",
    "next_observations",
    "behavior_prob",
    "behavior_log_prob",
    "pscore",
)
_EPISODE_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def _field(episode: Any, name: str) -> np.ndarray:
    """One field of a Minari episode, given as a dict or as an object with attributes."""
    if isinstance(episode, Mapping):
        if name not in episode:
            raise ValueError(f"an episode has no {name!r}")
        return np.asarray(episode[name])
    if not hasattr(episode, name):
        raise ValueError(f"an episode has no {name!r}")
    return np.asarray(getattr(episode, name))


def _minari_arrays(episodes) -> dict:
    """Minari's episode layout as one log: each episode's observations (one more than its
    steps: the final one last), its actions, rewards and flags, concatenated."""
    if len(episodes) == 0:
        raise ValueError("data: no episodes")
    parts = {name: [_field(e, name) for e in episodes] for name in _EPISODE_FIELDS}
    return {name: np.concatenate(values) for name, values in parts.items()}


def _npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """An .npz archive of `arrays` whose bytes depend on the arrays alone (no
    timestamps), so the same arrays stage as the same input and a run resumes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, values in arrays.items():
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            with z.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(values), allow_pickle=False)
    return buf.getvalue()


class _Staging:
    """In-memory inputs written as files the run reads, each at a path named by its
    content's digest (the same content, the same path: what a resumed run checks),
    removed when the run ends."""

    def __init__(self):
        self.dirs = []

    def file(self, name: str, payload: bytes) -> Path:
        digest = hashlib.sha256(payload).hexdigest()[:16]
        where = Path(tempfile.gettempdir()) / f"ssw-input-{digest}"
        where.mkdir(exist_ok=True)
        path = where / name
        path.write_bytes(payload)
        self.dirs.append(where)
        return path

    def data(self, data) -> Path:
        """`data` as the log file: a path as given, arrays as an .npz."""
        if isinstance(data, (str, os.PathLike)):
            return Path(data)
        if isinstance(data, Mapping):
            unknown = sorted(set(data) - set(_ARRAYS))
            if unknown:
                raise ValueError(
                    f"data: unknown arrays {unknown} (expected D4RL's or Minari's names: "
                    f"{', '.join(_ARRAYS)})"
                )
            arrays = {name: np.asarray(values) for name, values in data.items()}
        elif isinstance(data, (list, tuple)):
            arrays = _minari_arrays(data)
        else:
            raise TypeError(
                "data must be a dict of NumPy arrays (D4RL's names), a list of Minari "
                f"episodes, or a path; got {type(data).__name__}"
            )
        return self.file("log.npz", _npz_bytes(arrays))

    def json(self, value, name: str):
        """A dict as a JSON file (a path as given; None stays None)."""
        if value is None or isinstance(value, (str, os.PathLike)):
            return None if value is None else Path(value)
        return self.file(name, json.dumps(value, sort_keys=True).encode())

    def remove(self):
        for d in self.dirs:
            shutil.rmtree(d, ignore_errors=True)


def _takes_seeds(fn: Callable) -> bool:
    """Whether `fn` accepts a second positional argument (the per-state seeds)."""
    try:
        params = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):
        return False
    positional = [
        p
        for p in params
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
    ]
    return len(positional) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in positional)


class _Callable:
    """A policy callable as the native module asks it: `act(states, seeds)` and
    `log_probs(states, actions)`, each answer tagged with its kind."""

    def __init__(self, name: str, fn: Callable):
        self.fn = fn
        self.seeds = _takes_seeds(fn)
        qualname = getattr(fn, "__qualname__", type(fn).__qualname__)
        module = getattr(fn, "__module__", type(fn).__module__)
        # What the run records for this policy (and resumes by).
        self.label = f"python callable {name} ({module}.{qualname})"

    def act(self, states: np.ndarray, seeds):
        out = self.fn(states, seeds) if (self.seeds and seeds is not None) else self.fn(states)
        a = np.asarray(out)
        # Seeds come with a box's questions only: there a flat array is one action
        # dimension, whatever its dtype (integer torques included).
        if a.ndim == 1 and seeds is not None and np.issubdtype(a.dtype, np.number):
            return "vectors", np.ascontiguousarray(a.reshape(-1, 1), dtype=np.float64)
        if a.ndim == 1 and np.issubdtype(a.dtype, np.integer):
            return "actions", np.ascontiguousarray(a, dtype=np.int64)
        if a.ndim == 2 and seeds is None:
            return "probabilities", np.ascontiguousarray(a, dtype=np.float64)
        if a.ndim == 2:
            return "vectors", np.ascontiguousarray(a, dtype=np.float64)
        raise ValueError(
            f"returned an array of shape {a.shape} and dtype {a.dtype}: expected (n,) "
            "integer actions, (n, k) probabilities, or (n, k) action vectors"
        )

    def log_probs(self, states: np.ndarray, actions: np.ndarray):
        log_prob = getattr(self.fn, "log_prob", None)
        if log_prob is None:
            return (
                "unavailable",
                "the Python callable has no log_prob(states, actions) giving "
                "ln pi(a | s)",
            )
        values = np.asarray(log_prob(states, actions), dtype=np.float64).reshape(-1)
        return "log_probs", np.ascontiguousarray(values)


def _policy_entry(name: str, policy):
    """One policy as the native module takes it: (name, kind, value)."""
    if isinstance(policy, (str, os.PathLike)):
        return name, "file", str(policy)
    if isinstance(policy, Mapping) and set(policy) == {"command"}:
        return name, "command", str(policy["command"])
    if callable(policy):
        return name, "callable", _Callable(name, policy)
    raise TypeError(
        f"policy {name!r}: expected a callable, a policy file's path, or "
        f"{{'command': 'PROGRAM ARGS'}}; got {type(policy).__name__}"
    )


class Evaluations:
    """What `ssw.evaluate` returns: every policy's evaluation and the selection table.

    `evaluations[name]` is the policy's `evaluation.json` as a dict; `selection` the
    `selection.json`; `to_dict()` both."""

    def __init__(self, names, evaluations, selection, table, out):
        self.table = table
        self.names = list(names)
        self.evaluations = dict(zip(self.names, evaluations))
        self.selection = selection
        self.out = out

    @property
    def values(self) -> dict:
        """Each policy's value per method that ran (OPERA and BVFT among them), as the
        selection table holds them."""
        return {row["name"]: dict(row["values"]) for row in self.selection["policies"]}

    @property
    def intervals(self) -> dict:
        """Each policy's value interval `(lo, hi)` per method that has one."""
        return {
            row["name"]: {m: tuple(i) for m, i in row["intervals"].items()}
            for row in self.selection["policies"]
        }

    @property
    def warnings(self) -> dict:
        """Each policy's warnings: kind, message, the methods they concern, the remedy."""
        return {n: list(e["warnings"]) for n, e in self.evaluations.items()}

    @property
    def recommended(self) -> dict:
        """Each policy's recommended value (the pick method's) and interval (that
        method's widened to hold FQE's and MB's, where it has one), as the selection
        table gives them: `{name: {"method", "value", "interval"}}`."""
        method = self.selection.get("pick_method")
        out = {}
        for row in self.selection.get("policies", []):
            out[row["name"]] = {
                "method": method,
                "value": None if method is None else row["values"].get(method),
                "interval": row.get("recommended_interval"),
            }
        return out

    def rows(self) -> list:
        """The selection table as rows: one per policy and method."""
        rows = []
        intervals = self.intervals
        for name, values in self.values.items():
            for method, value in values.items():
                lo, hi = intervals[name].get(method, (None, None))
                rows.append(
                    {"policy": name, "method": method, "value": value, "lo": lo, "hi": hi}
                )
        return rows

    def to_pandas(self):
        """The rows as a pandas DataFrame (pandas must be installed)."""
        import pandas as pd

        return pd.DataFrame(self.rows())

    def to_dict(self) -> dict:
        """What the output directory holds: `policies/NAME/evaluation.json` by name and
        `selection.json`."""
        return {"policies": dict(self.evaluations), "selection": self.selection}

    def __str__(self) -> str:
        """The selection table as `ssw evaluate` prints it."""
        return self.table

    def __repr__(self) -> str:
        return self.table


def evaluate(
    data,
    spec,
    policies: Mapping[str, Any],
    *,
    queries=None,
    truth=None,
    out=None,
    progress: bool = True,
    **options,
) -> Evaluations:
    """Evaluates every policy of `policies` on the log `data`.

    data: a dict of NumPy arrays by D4RL's names (observations, actions, rewards,
      terminals, timeouts, optional next_observations; or Minari's terminations and
      truncations), a list of Minari episodes, or a log file's path (CSV, JSON lines,
      .npz).
    spec: the task spec, a dict or a JSON file's path (docs/inputs.md).
    policies: name -> a Python callable (a batch of states, shape (n, d) float64, to
      actions (n,) ints, probabilities (n, k), or action vectors (n, k); a stochastic
      continuous callable takes the per-state seeds as a second argument), a policy
      file's path, or {"command": "PROGRAM ARGS"}. A callable with a `log_prob(states,
      actions)` attribute gives importance sampling its probabilities.
    queries: optional (state, action) queries (a CSV path); truth: the policies' true
      values (a dict or a JSON path), which adds DOPE's metrics.
    out: the output directory, written as the CLI writes it and resumed the same way;
      without it the run writes to a temporary directory it removes.
    progress: the run's progress on standard error.
    options: the CLI's options by their names (members=5, fqe_steps=75000,
      perturbation="bootstrap", ...; see `ssw evaluate --help`).

    Raises ValueError for bad inputs or options, RuntimeError naming the policy and the
    batch where a policy fails, KeyboardInterrupt at Ctrl-C (what was written is kept).
    """
    entries = [_policy_entry(str(n), p) for n, p in policies.items()]
    if not entries:
        raise ValueError("policies: give at least one")
    staging = _Staging()
    scratch = None if out is not None else tempfile.mkdtemp(prefix="ssw-run-")
    target = Path(out) if out is not None else Path(scratch) / "run"
    try:
        evaluations, selection, table = _ssw.evaluate(
            staging.data(data),
            staging.json(spec, "spec.json"),
            None if queries is None else Path(queries),
            staging.json(truth, "truth.json"),
            entries,
            json.dumps(options),
            target,
            progress,
        )
    except RuntimeError as e:
        if out is None:
            # The run's directory was temporary: say so instead of naming it.
            text = str(e).replace(
                str(target / "policies"),
                "a temporary directory, removed (pass out= to keep them and resume)",
            ).replace(str(target), "the run")
            raise RuntimeError(text) from None
        raise
    finally:
        staging.remove()
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    return Evaluations(
        [e[0] for e in entries],
        [json.loads(e) for e in evaluations],
        json.loads(selection),
        table,
        None if out is None else Path(out),
    )


def combine(document, rule: str = "ssw", c: float | None = None) -> dict:
    """`ssw combine`: SSW (or `rule`: avg, opera, bvft, pssw) of the methods' ensemble
    predictions in `document` (a dict or JSON text; `ssw combine --help` gives the
    schema); returns the output document as a dict."""
    text = document if isinstance(document, str) else json.dumps(document)
    return json.loads(_ssw.combine(text, rule, c))

#!/usr/bin/env bash
# The Python package's tests (python/tests): a fresh virtual environment, the package
# built by maturin and installed from ./python as a user installs it, then pytest, which
# compares with the command line. Needs python3 with venv and PyPI (maturin, numpy and
# pytest are installed into the environment).
#
# The build uses cargo's dev profile (the settings `cargo test` builds with) and the
# library's default features beside the binding's, so that after `cargo test` the library
# and its dependencies are reused rather than built again (the two manifests align the
# shared dependencies' features for it): only pyo3, numpy and the binding are compiled.
# A user's `pip install ./python` builds the release profile without the command line's
# features.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/python-venv
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
MATURIN_PEP517_ARGS="--profile dev --features pyo3/extension-module,ssw/default" "$venv/bin/python" -m pip install --quiet "./python[test]"
# The tests compare with the command line `cargo test` builds (a no-op after it; a plain
# `cargo run` would build it again without the dev-dependencies' features).
cargo test --no-run --quiet
SSW_CLI="$PWD/target/debug/ssw" "$venv/bin/python" -m pytest -q python/tests

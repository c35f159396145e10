#!/usr/bin/env bash
# The Python package's tests (python/tests): a fresh virtual environment, the package
# built by maturin and installed from ./python as a user installs it, then pytest. The
# tests compare against the command line, run through `cargo run`. Needs python3 with
# venv and PyPI (maturin, numpy, pytest are installed into the environment).
#
# The build uses cargo's dev profile (optimized, as every test build here), so that after
# `cargo test` the library's dependencies are reused rather than built again; a user's
# `pip install ./python` builds the release profile.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/python-venv
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
MATURIN_PEP517_ARGS="--profile dev" "$venv/bin/python" -m pip install --quiet "./python[test]"
"$venv/bin/python" -m pytest -q python/tests

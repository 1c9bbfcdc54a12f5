#!/usr/bin/env bash
# Set up everything a fresh machine needs: a virtual environment in the repo with the
# package and its pinned dependencies.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[dev]'

#!/usr/bin/env bash
# Set up everything a fresh machine needs: a virtual environment in the repo with the
# package and its pinned dependencies, and the headless Chromium the viewer's browser tests
# drive (Debian's: Playwright's own browser download cannot work here).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x /usr/bin/chromium ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[dev]'

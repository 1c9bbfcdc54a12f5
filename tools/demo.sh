#!/usr/bin/env bash
# Set up, then run the headline scenario headless (Table II, vertical square at 15 mT) and
# say where its report is.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
export MUJOCO_GL=egl
.venv/bin/twin run scenarios/vertical_square_15mT.toml --out out

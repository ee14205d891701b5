#!/usr/bin/env bash
# Set up (if needed) and reproduce the paper's scenario with the EWF expert: tables, JSON, figures.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test
exec .venv/bin/python -m ewf_env.paper --out "${1:-results/paper}"

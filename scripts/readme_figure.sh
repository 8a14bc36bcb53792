#!/usr/bin/env bash
# Redraws the README's figure (docs/images/steps.png): Exp 4 on the simulated board, seed 1.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
.venv/bin/tiltlog simulate steps -o "$tmp/steps.mcap" --seed 1 >/dev/null
.venv/bin/tiltlog plot "$tmp/steps.mcap" -o docs/images/steps.png --force 2>/dev/null

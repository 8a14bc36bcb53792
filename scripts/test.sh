#!/usr/bin/env bash
# Sets up, from nothing, everything the tests need, then runs them:
#   the package with its test extras in .venv, the Node real clients (tests/js, from the
#   lockfile), R (Debian's r-base-core) for the CSV checks and tmux for the live panel test;
#   and, in .venv-min, the package at the minimum versions it declares, for the CLI's tests.
#   Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "test.sh: creating .venv"
  "$PYTHON" -m venv .venv
fi
echo "test.sh: installing tiltlog[test] into .venv"
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e '.[test]'

bash scripts/install_js.sh

# Debian packages the real-client tests use: R reads the CSV exports, tmux is the terminal
# the live record panel is driven in.
missing=()
command -v Rscript >/dev/null 2>&1 || missing+=(r-base-core)
command -v tmux >/dev/null 2>&1 || missing+=(tmux)
if [ ${#missing[@]} -gt 0 ]; then
  echo "test.sh: installing ${missing[*]}"
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

echo "test.sh: ruff"
.venv/bin/ruff check .
echo "test.sh: lint-imports (the layers in pyproject.toml)"
.venv/bin/lint-imports --no-cache | tail -n 1

# The declared lower bounds must be true: every direct dependency at its minimum
# (constraints/minimum.txt) in a fresh venv, then the CLI's tests there.
echo "test.sh: the declared minimum versions, in a fresh .venv-min"
rm -rf .venv-min
"$PYTHON" -m venv .venv-min
.venv-min/bin/python -m pip install --quiet --disable-pip-version-check \
  -c constraints/minimum.txt -e '.[test]'
.venv-min/bin/python -m pytest -q -p no:cacheprovider tests/cli

echo "test.sh: pytest"
exec .venv/bin/python -m pytest "$@"

#!/usr/bin/env bash
# Sets up, from nothing, everything the tests need, then runs them:
#   the package with its test extras in .venv, the Node real clients (tests/js, from the
#   lockfile), and R (Debian's r-base-core) for the CSV checks. Extra arguments go to pytest.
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

if ! command -v Rscript >/dev/null 2>&1; then
  echo "test.sh: installing R (r-base-core) for the CSV tests"
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends r-base-core >/dev/null
fi

echo "test.sh: ruff"
.venv/bin/ruff check .
echo "test.sh: pytest"
exec .venv/bin/python -m pytest "$@"

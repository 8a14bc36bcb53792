#!/usr/bin/env bash
# Install the Node.js real clients (tests/js) exactly from package-lock.json.
# Idempotent: runs `npm ci` only when node_modules is missing or was installed from another
# lockfile (tracked by a stamp holding the lockfile's sha256, which tests/realclients.py checks).
set -euo pipefail
cd "$(dirname "$0")/../tests/js"

stamp=node_modules/.tiltlog-install-stamp
want=$(sha256sum package-lock.json | cut -d' ' -f1)

if [[ -d node_modules && -f $stamp && "$(cat "$stamp")" == "$want" ]]; then
    echo "install_js: tests/js/node_modules is up to date with package-lock.json; nothing to do"
    exit 0
fi

if [[ ! -d node_modules ]]; then
    echo "install_js: tests/js/node_modules is missing; running npm ci"
else
    echo "install_js: package-lock.json changed since the last install; running npm ci"
fi
command -v node >/dev/null || { echo "install_js: node is not installed" >&2; exit 1; }
echo "install_js: node $(node --version), npm $(npm --version)"
npm ci --no-audit --no-fund
echo "$want" > "$stamp"
echo "install_js: done"

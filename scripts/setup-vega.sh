#!/usr/bin/env bash
# Installs vega/package-lock.json (vega, vega-lite, vega-embed) into vega/node_modules, where the
# page of `dvc plots show` (vega/plots.html) loads them from, so the plots draw offline.
# Idempotent: a stamp of the lock in node_modules; `npm ci` runs only when it differs. Without
# npm, or when `npm ci` fails (no registry: one try per file, 21 s on a DNS failure where npm's
# default retries took 95 s), it says so in one line and the set-up goes on; the page then
# names what is missing instead of drawing. A lock that failed is not tried again by later
# set-ups (each would wait for the registry again) until `bash scripts/setup-vega.sh --retry`.
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../vega"
stamp=node_modules/.tactilegcn-lock-stamp
failed=.npm-ci-failed  # git-ignored (vega/.gitignore): the lock's hash when npm ci failed on it
want=$(sha256sum package-lock.json | cut -d' ' -f1)
[[ "$(cat "$stamp" 2> /dev/null)" == "$want" ]] && exit 0
if ! command -v npm > /dev/null; then
  echo "setup-vega: npm not found: dvc plots show's page needs vega/node_modules (npm ci in vega/)"
  exit 0
fi
if [[ "${1:-}" != --retry && "$(cat "$failed" 2> /dev/null)" == "$want" ]]; then
  echo "setup-vega: npm ci failed on this vega/package-lock.json before" \
    "(bash scripts/setup-vega.sh --retry tries again)"
  exit 0
fi
echo "setup-vega: installing vega/package-lock.json into vega/node_modules"
if npm ci --no-audit --no-fund --ignore-scripts --prefer-offline --fetch-retries=0 \
  --fetch-timeout=30000 --loglevel=error > /dev/null; then
  echo "$want" > "$stamp"
  rm -f "$failed"
else
  echo "$want" > "$failed"
  echo "setup-vega: npm ci failed in vega/: dvc plots show's page will not draw until it succeeds"
fi

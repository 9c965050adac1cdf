#!/usr/bin/env bash
# Installs everything showme needs on a fresh Debian machine (run as root for
# the Debian packages): a virtual environment in .venv, torch==2.13.0 FIRST
# (the local CPU build), then the package with the extras given as arguments.
#   bash scripts/setup.sh            # the package
#   bash scripts/setup.sh test       # the package and the test tools
# A stamp file makes a second run with the same pyproject.toml a no-op.
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3

# Debian packages: none are required by the current code; the list lives
# here so that later stages (offscreen rendering) add theirs in one place.
DEB_PACKAGES="${SHOWME_DEB_PACKAGES:-}"
missing=""
for p in $DEB_PACKAGES; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  echo "[setup] installing Debian packages:$missing"
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq $missing
  else echo "[setup] not root: install these yourself: sudo apt-get install$missing" >&2; fi
fi

if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $PY"
  "$PY" -m venv .venv
fi
stamp=".venv/.showme-installed-${extras:-base}"
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  echo "[setup] .venv is up to date"
  exit 0
fi
.venv/bin/python -m pip install -q --upgrade pip
# torch first: the local CPU wheel; any other order pulls a multi-GB CUDA build.
.venv/bin/python -m pip install -q "torch==2.13.0"
if [ -n "$extras" ]; then spec=".[${extras}]"; else spec="."; fi
.venv/bin/python -m pip install -q -e "$spec"
echo "$want" > "$stamp"
echo "[setup] installed showme${extras:+ with extras: $extras}"

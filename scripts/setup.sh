#!/usr/bin/env bash
# Set up harvest-bt: system packages (Debian), then a Python >= 3.12 virtual environment at .venv
# with the project installed editable, its test dependencies and Ray (eval/collect --workers).
# Safe to run again: an up-to-date environment is only re-pointed at this checkout. HARVEST_BT_VENV
# puts the environment elsewhere (e.g. a cache keyed by pyproject.toml) and links .venv to it.
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
if command -v dpkg >/dev/null 2>&1; then
  for pkg in libusb-1.0-0 graphviz; do dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg"); done
fi
if ((${#need[@]})); then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
  else
    echo "setup: missing system packages; run: sudo apt-get install ${need[*]}" >&2
    exit 1
  fi
fi

find_python() {
  local c
  for c in python3.13 python3.12 python3; do
    if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then
      echo "$c"; return
    fi
  done
  if command -v pyenv >/dev/null 2>&1; then
    for v in $(pyenv versions --bare | grep -E '^3\.(1[2-9])' | sort -rV); do
      echo "env PYENV_VERSION=$v python3"; return
    done
  fi
  echo "setup: harvest-bt needs Python >= 3.12 (LeRobot 0.6); none found" >&2
  exit 1
}

venv="${HARVEST_BT_VENV:-.venv}"
stamp=$(sha256sum pyproject.toml | cut -c1-16)
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$venv/.harvest-bt-stamp" 2>/dev/null)" != "$stamp" ]; then
  py=$(find_python)
  mkdir -p "$(dirname "$venv")"
  free_gb=$(df -Pk "$(dirname "$venv")" | awk 'NR == 2 {print int($4 / 1048576)}')
  if [ "$free_gb" -lt 8 ]; then
    echo "setup: the environment needs about 8 GB free in $(dirname "$venv"); only ${free_gb} GB free" >&2
    exit 1
  fi
  [ -x "$venv/bin/python" ] || $py -m venv "$venv"
  echo "setup: installing harvest-bt and its dependencies into $venv (torch and LeRobot: a few GB, minutes)" >&2
  "$venv/bin/python" -m pip install -q --upgrade pip
  "$venv/bin/python" -m pip install -q -e '.[test,ray]'
  echo "$stamp" > "$venv/.harvest-bt-stamp"
else
  "$venv/bin/python" -m pip install -q --no-deps -e . 2>/dev/null  # point the editable install at this checkout
fi
if [ "$venv" != ".venv" ]; then ln -sfn "$venv" .venv; fi

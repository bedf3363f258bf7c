#!/usr/bin/env bash
# Idempotent set-up: Debian packages, the Python venv, and a Release catkin build.
# On a machine already set up each step sees it has nothing to do and the whole
# script takes seconds. Usage: scripts/setup.sh [--no-build]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

build=1
for arg in "$@"; do
  case "$arg" in
    --no-build) build=0 ;;
    -h|--help) sed -n '2,4p' "$0"; exit 0 ;;
    *) echo "setup.sh: unknown argument '$arg'" >&2; exit 2 ;;
  esac
done

log() { printf '[setup] %s\n' "$*"; }

# 1. Debian packages (one list: scripts/apt-packages.txt)
mapfile -t pkgs < <(grep -v '^\s*#' scripts/apt-packages.txt | sed '/^\s*$/d')
missing=()
for p in "${pkgs[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done
if ((${#missing[@]})); then
  log "installing ${#missing[@]} Debian packages: ${missing[*]}"
  SUDO=""; [[ $(id -u) -eq 0 ]] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  log "Debian packages: all ${#pkgs[@]} present"
fi

# 2. Python venv on Debian's interpreter, so rospy, cv2 and cv_bridge import
stamp=.venv/.requirements.sha256
want=$(cat requirements.txt constraints.txt | sha256sum | cut -d" " -f1)
if [[ ! -x .venv/bin/python ]]; then
  log "creating .venv from /usr/bin/python3"
  /usr/bin/python3 -m venv --system-site-packages .venv
fi
if [[ ! -f $stamp || "$(cat $stamp)" != "$want" ]]; then
  log "installing pinned Python packages (requirements.txt)"
  .venv/bin/pip install -q --disable-pip-version-check -r requirements.txt
  echo "$want" > $stamp
else
  log "Python packages: up to date"
fi
ln -sf ../../scripts/ssma .venv/bin/ssma

# 3. catkin build in Release
if ((build)); then
  log "catkin_make (Release)"
  catkin_make -DCMAKE_BUILD_TYPE=Release -DPYTHON_EXECUTABLE="$root/.venv/bin/python" -DPython3_EXECUTABLE="$root/.venv/bin/python" \
    -DCATKIN_ENABLE_TESTING=ON -j"$(nproc)" all tests > build.log 2>&1 || { tail -50 build.log; log "build failed (full log: build.log)"; exit 1; }
  log "build ok"
fi

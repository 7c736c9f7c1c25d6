#!/usr/bin/env bash
# Installs what AquaBot needs on a fresh Debian machine, idempotently:
#   1. Debian packages for the opencv, tch and gilrs builds, the sqlite3 shell, PostgreSQL's
#      server (the tests start one for studies shared by workers) and Chromium (the tests take a
#      screenshot of optuna-dashboard serving our store, headless) and Xvfb (the tests open the
#      pilot's window of `aquabot teleop` on a virtual display);
#   2. a project-local Python venv (.venv, ignored by git) with torch (for libtorch, which tch links)
#      and optuna (used by the tests to read our trial store, and as the outside anchor among
#      optimisers, with scipy and cmaes for its GP and CMA-ES samplers), pymavlink and MAVProxy
#      (the tests' independent MAVLink peers and router), psycopg2 (optuna on PostgreSQL);
#   3. the release build of the `aquabot` binary.
# Sourced by ./run.sh and ./test.sh; safe to run again at any time.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

TORCH_VERSION="2.13.0"   # tch 0.26 expects exactly this libtorch
OPTUNA_VERSION="5.1.0"   # the Optuna release whose RDB schema migrations/ follows
PYMAVLINK_VERSION="2.4.50"  # an independent MAVLink implementation: the tests' ground station and vehicle
MAVPROXY_VERSION="1.8.75"   # a real ground station and router, put between a campaign and the served sim
SCIPY_VERSION="1.17.1"      # Optuna's GPSampler needs it (the last release for Python 3.11)
CMAES_VERSION="0.13.1"      # Optuna's CmaEsSampler needs it
PSYCOPG2_VERSION="2.9.13"   # optuna's driver for PostgreSQL studies (the tests load ours with it)
# LeRobot reads our exported datasets in the tests. 0.4.4 is the newest for Python 3.11; it pins
# torch<2.11, so it goes in without its dependency list, with what its dataset loader imports
# (torchvision matching our torch, Hugging Face datasets, PyAV): the loader runs on torch 2.13.
LEROBOT_VERSION="0.4.4"
OPTUNA_DASHBOARD_VERSION="0.21.0"  # the tests serve our store with it and read its HTTP API
# LeRobot's video decoder (its loader's default; its PyAV path needs torchvision's VideoReader,
# which torchvision 0.28 no longer has). 1.0.0 loads on torch 2.13 with Debian's FFmpeg 5
# (libavdevice59); pip's torch pin is not taken (no deps).
TORCHCODEC_VERSION="1.0.0"
RERUN_SDK_VERSION="0.36.3"  # the release of the rerun crate we record with: its viewer, and the tests' reader
LEROBOT_DEPS=("torchvision==0.28.0" "datasets==4.8.5" "huggingface-hub==0.35.3" "accelerate==1.16.0" "av==15.1.0" "draccus==0.10.0" "einops==0.8.2" "jsonlines==4.0.0" "termcolor==3.4.0" "deepdiff==8.6.2")
DEB_PACKAGES=(libopencv-dev clang libclang-dev libudev-dev pkg-config libfontconfig1-dev libfreetype-dev fonts-dejavu-core libsqlite3-dev sqlite3 postgresql chromium xvfb libavdevice59)

log() { printf '[bootstrap] %s\n' "$*" >&2; }

missing=()
for p in "${DEB_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

VENV="$ROOT/.venv"
# Room for what is still missing, said before pip or cargo fail half-way with "No space left on
# device": the venv holds about 7 GiB (torch with its CUDA libraries), the release build with
# the tests about 5 GiB.
need_gib=1
[ -x "$VENV/bin/python" ] || need_gib=$((need_gib + 8))
[ -d "$ROOT/target/release" ] || need_gib=$((need_gib + 5))
free_gib=$(( $(df -Pk "$ROOT" | awk 'NR==2 {print $4}') / 1048576 ))
if [ "$free_gib" -lt "$need_gib" ]; then
  log "error: $free_gib GiB free on the disk that holds $ROOT; what is missing there (.venv about 8 GiB, target/ about 5 GiB) needs about $need_gib GiB: free some and run again"
  exit 1
fi
if ! "$VENV/bin/python" -c "import torch, optuna, sys; sys.exit(0 if torch.__version__.split('+')[0]=='$TORCH_VERSION' and optuna.__version__=='$OPTUNA_VERSION' else 1)" 2>/dev/null; then
  log "creating the Python venv at .venv with torch==$TORCH_VERSION and optuna==$OPTUNA_VERSION (a few minutes)"
  [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check "torch==$TORCH_VERSION" "optuna==$OPTUNA_VERSION"
fi
if ! "$VENV/bin/python" -c "import pymavlink, sys; sys.exit(0 if pymavlink.__version__=='$PYMAVLINK_VERSION' else 1)" 2>/dev/null \
   || [ "$("$VENV/bin/pip" show MAVProxy 2>/dev/null | sed -n 's/^Version: //p')" != "$MAVPROXY_VERSION" ]; then
  log "installing pymavlink==$PYMAVLINK_VERSION and MAVProxy==$MAVPROXY_VERSION into .venv"
  "$VENV/bin/pip" install -q --disable-pip-version-check "pymavlink==$PYMAVLINK_VERSION" "MAVProxy==$MAVPROXY_VERSION"
fi
if ! "$VENV/bin/python" -c "import scipy, cmaes, sys; sys.exit(0 if (scipy.__version__, cmaes.__version__)==('$SCIPY_VERSION', '$CMAES_VERSION') else 1)" 2>/dev/null; then
  log "installing scipy==$SCIPY_VERSION and cmaes==$CMAES_VERSION into .venv (Optuna's GP and CMA-ES samplers)"
  "$VENV/bin/pip" install -q --disable-pip-version-check "scipy==$SCIPY_VERSION" "cmaes==$CMAES_VERSION"
fi

if ! "$VENV/bin/python" -c "import psycopg2, sys; sys.exit(0 if psycopg2.__version__.split()[0]=='$PSYCOPG2_VERSION' else 1)" 2>/dev/null; then
  log "installing psycopg2-binary==$PSYCOPG2_VERSION into .venv (optuna on PostgreSQL)"
  "$VENV/bin/pip" install -q --disable-pip-version-check "psycopg2-binary==$PSYCOPG2_VERSION"
fi

if [ "$("$VENV/bin/pip" show lerobot 2>/dev/null | sed -n 's/^Version: //p')" != "$LEROBOT_VERSION" ] \
   || ! "$VENV/bin/python" -c "import lerobot.datasets.lerobot_dataset" 2>/dev/null; then
  log "installing lerobot==$LEROBOT_VERSION (its dataset loader) into .venv"
  "$VENV/bin/pip" install -q --disable-pip-version-check --no-deps "lerobot==$LEROBOT_VERSION"
  "$VENV/bin/pip" install -q --disable-pip-version-check "${LEROBOT_DEPS[@]}"
fi

if [ "$("$VENV/bin/pip" show torchcodec 2>/dev/null | sed -n 's/^Version: //p')" != "$TORCHCODEC_VERSION" ]; then
  log "installing torchcodec==$TORCHCODEC_VERSION into .venv (LeRobot's video decoder)"
  "$VENV/bin/pip" install -q --disable-pip-version-check --no-deps "torchcodec==$TORCHCODEC_VERSION"
fi

if [ "$("$VENV/bin/pip" show optuna-dashboard 2>/dev/null | sed -n 's/^Version: //p')" != "$OPTUNA_DASHBOARD_VERSION" ]; then
  log "installing optuna-dashboard==$OPTUNA_DASHBOARD_VERSION into .venv"
  "$VENV/bin/pip" install -q --disable-pip-version-check "optuna-dashboard==$OPTUNA_DASHBOARD_VERSION"
fi

if ! "$VENV/bin/python" -c "import rerun, sys; sys.exit(0 if rerun.__version__=='$RERUN_SDK_VERSION' else 1)" 2>/dev/null; then
  log "installing rerun-sdk==$RERUN_SDK_VERSION into .venv (Rerun's viewer and reader)"
  "$VENV/bin/pip" install -q --disable-pip-version-check "rerun-sdk==$RERUN_SDK_VERSION"
fi

# tch's build script (torch-sys) finds libtorch through this venv's torch; build.rs bakes its path
# into the binaries' rpath, so nothing needs LD_LIBRARY_PATH at run time.
export VIRTUAL_ENV="$VENV"
export PATH="$VENV/bin:$PATH"
export LIBTORCH_USE_PYTORCH=1

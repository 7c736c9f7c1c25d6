#!/usr/bin/env bash
# The whole test suite. Installs what is missing (Debian packages, the .venv with torch and
# optuna), then runs every test in release mode (the simulator and training need optimised code).
set -euo pipefail
cd "$(dirname "$0")"
source scripts/bootstrap.sh
cargo test --release --no-fail-fast "$@"

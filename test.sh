#!/usr/bin/env bash
# The whole test suite. Installs what is missing (Debian packages, the .venv with torch and
# optuna), then runs every test of the workspace in release mode (the simulator and training need
# optimised code), then clippy with warnings as errors.
set -euo pipefail
cd "$(dirname "$0")"
source scripts/bootstrap.sh
status=0
cargo test --release --workspace --no-fail-fast "$@" || status=$?
cargo clippy --release --workspace --all-targets -- -D warnings || status=$?
exit $status

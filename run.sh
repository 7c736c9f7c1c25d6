#!/usr/bin/env bash
# The main job on the simulator. Installs what is missing (Debian packages, the .venv with
# torch), builds the release binary, then runs the job. Any arguments are passed to `aquabot`
# instead, e.g. `./run.sh validate tasks/grasping.yaml`.
set -euo pipefail
cd "$(dirname "$0")"
source scripts/bootstrap.sh
cargo build --release --quiet
AQUABOT=target/release/aquabot
if [ $# -gt 0 ]; then
  exec "$AQUABOT" "$@"
fi
# Until the episode engine lands, the main job checks the native back ends and every shipped spec.
"$AQUABOT" doctor
"$AQUABOT" validate tasks/*.yaml experiments/*.yaml

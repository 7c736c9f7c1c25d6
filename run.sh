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
# The main job: validate every shipped spec, then the grasping self-learning campaign over the
# scripted expert on the simulator, stored in runs/aquabot.db (rerunning resumes it; once its
# budget is met it only prints the summary). With a trained BC policy the full pipeline follows.
"$AQUABOT" validate tasks/*.yaml experiments/*.yaml
"$AQUABOT" run experiments/grasping_self_learning_expert.yaml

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
# The main job, on the simulator, every result in runs/aquabot.db:
#  1. validate every shipped spec;
#  2. self-learning over the scripted expert (experiments/grasping_self_learning_expert.yaml);
#  3. behaviour cloning of grasping when no trained policy is present: collect the expert's
#     demonstrations (runs/demos/grasping.db; an interrupted collection is completed, not
#     repeated), train at the task's CPU settings (runs/checkpoints/grasping.safetensors);
#  4. evaluate the BC policy (Table I) and run the self-learning campaign on it (Fig. 5).
# Rerunning resumes each campaign; a campaign whose budget is met only prints its summary.
"$AQUABOT" validate tasks/*.yaml experiments/*.yaml
"$AQUABOT" run experiments/grasping_self_learning_expert.yaml
if [ ! -f runs/checkpoints/grasping.safetensors ]; then
  "$AQUABOT" demos collect --task tasks/grasping.yaml --out runs/demos/grasping.db
  # Trained under another name and moved when done, so an interrupted run trains again.
  "$AQUABOT" train --task tasks/grasping.yaml --dataset runs/demos/grasping.db --out runs/checkpoints/grasping.partial.safetensors
  mv runs/checkpoints/grasping.partial.safetensors runs/checkpoints/grasping.safetensors
fi
"$AQUABOT" run experiments/bc_evaluation.yaml
"$AQUABOT" run experiments/grasping_self_learning.yaml

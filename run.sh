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
#     demonstrations (runs/demos/grasping.db), train at the task's CPU settings, then one DAgger
#     round: that policy drives 60 episodes while the expert labels them, and the policy is
#     fine-tuned on the grown dataset (runs/checkpoints/grasping.safetensors). Interrupted
#     collections are completed, not repeated; checkpoints are moved into place when complete;
#  4. evaluate the BC policy (Table I) and the expert at base speed, and run the self-learning
#     campaign on the BC policy (Fig. 5, with both as reference lines).
# Rerunning resumes each campaign; a campaign whose budget is met only prints its summary.
"$AQUABOT" validate tasks/*.yaml experiments/*.yaml
"$AQUABOT" run experiments/grasping_self_learning_expert.yaml
if [ ! -f runs/checkpoints/grasping.safetensors ]; then
  DEMOS=runs/demos/grasping.db
  ROUND0=runs/checkpoints/grasping.round0.safetensors
  "$AQUABOT" demos collect --task tasks/grasping.yaml --out "$DEMOS"
  if [ ! -f "$ROUND0" ]; then
    "$AQUABOT" train --task tasks/grasping.yaml --dataset "$DEMOS" --out runs/checkpoints/grasping.partial.safetensors
    mv runs/checkpoints/grasping.partial.safetensors "$ROUND0"
  fi
  # DAgger on seeds the demonstrations and the evaluation do not use.
  "$AQUABOT" demos collect --task tasks/grasping.yaml --episodes 60 --seed 5000 --stage-timeout 25 \
    --dagger "$ROUND0" --out "$DEMOS"
  "$AQUABOT" train --task tasks/grasping.yaml --dataset "$DEMOS" --init "$ROUND0" --epochs 4 \
    --out runs/checkpoints/grasping.partial.safetensors
  mv runs/checkpoints/grasping.partial.safetensors runs/checkpoints/grasping.safetensors
fi
"$AQUABOT" run experiments/bc_evaluation.yaml
# The expert at base speed: the human-operator line of the learning curve.
"$AQUABOT" run experiments/grasping_expert_baseline.yaml
"$AQUABOT" run experiments/grasping_self_learning.yaml

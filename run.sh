#!/usr/bin/env bash
# The main job on the simulator. Installs what is missing (Debian packages, the .venv with
# torch), builds the release binary, then runs the job. Any arguments are passed to `aquabot`
# instead, e.g. `./run.sh validate tasks/grasping.yaml`.
set -euo pipefail
cd "$(dirname "$0")"
source scripts/bootstrap.sh
cargo build --release --quiet
AQUABOT=target/release/aquabot
if [ $# -gt 0 ] && [ "$1" != quick ] && [ "$1" != currents ] && [ "$1" != decoders ]; then
  exec "$AQUABOT" "$@"
fi

# step K N WHAT: says which of the job's N steps starts, how long the job has run and about how
# long the rest will take (see eta_left below).
job_started=$SECONDS
step_started=$SECONDS
current_step=
step() {
  local now=$SECONDS
  if [ -n "$current_step" ]; then record_step "$current_step" $((now - step_started)); fi
  current_step=$1
  step_started=$now
  local elapsed=$((now - job_started)) left=""
  if [ "$1" != done ]; then left=$(eta_left "$1" "$2"); fi
  printf '\n[run.sh] step %s of %s (%dm%02ds in%s): %s\n' "$1" "$2" $((elapsed / 60)) $((elapsed % 60)) "$left" "$3"
}

# How long each step takes, in seconds, on a quiet 2-core host whose 512x512 matrix product
# (`aquabot bench host`) ran at REF GFLOP/s: `JOB STEP SECONDS REF` lines. The shipped ones
# (scripts/run_times.tsv) were measured here; each step's own time on this machine, when it did
# its work (not a resumed step that found it done), is kept in runs/run_times.tsv and used
# instead. The time left is the remaining steps' seconds scaled by REF over the host's speed
# now, then by how much slower or faster than estimated the finished steps ran. A CPU that
# computes bf16 natively trains in bf16 (`aquabot train`; `bench host` says which), 2-3x faster
# than its fp32 GFLOP/s say, so its steps are kept apart as JOB+bf16.
job=${1:-full}
host_json=$("$AQUABOT" bench host --json 2>/dev/null || true)
host_ref=$(sed -nE 's/.*"reference_gflops":([0-9.eE+-]+).*/\1/p' <<< "$host_json")
timing=$job
if [[ "$host_json" == *'"training_precision":"bf16"'* ]]; then timing=$job+bf16; fi
host_ref=${host_ref:-0}
estimated_done=0
actual_done=0
step_estimate() {
  local f line=""
  for f in runs/run_times.tsv scripts/run_times.tsv; do
    [ -f "$f" ] || continue
    line=$(awk -v j="$timing" -v s="$1" '$1 == j && $2 == s { l = $3 " " $4 } END { print l }' "$f")
    [ -n "$line" ] && break
  done
  # Seconds scaled to this host's speed now (unscaled when either reference is unknown).
  [ -n "$line" ] && awk -v l="$line" -v r="$host_ref" 'BEGIN { split(l, a, " "); print (r > 0 && a[2] > 0) ? a[1] * a[2] / r : a[1] }'
  return 0
}
record_step() {
  local estimate
  estimate=$(step_estimate "$1")
  if [ -n "$estimate" ]; then
    # A step that took under a quarter of its estimate found its work done (a resumed job):
    # neither its figure nor the scaling learns from it.
    if awk -v t="$2" -v e="$estimate" 'BEGIN { exit !(t < e / 4) }'; then return 0; fi
    estimated_done=$(awk -v a="$estimated_done" -v b="$estimate" 'BEGIN { print a + b }')
    actual_done=$((actual_done + $2))
  fi
  mkdir -p runs
  printf '%s\t%s\t%s\t%s\n' "$timing" "$1" "$2" "$host_ref" >> runs/run_times.tsv
}
eta_left() {
  local k total=0 e untimed=""
  for ((k = $1; k <= $2; k++)); do
    e=$(step_estimate "$k")
    if [ -z "$e" ]; then
      untimed="$untimed $k"
    else
      total=$(awk -v a="$total" -v b="$e" 'BEGIN { print a + b }')
    fi
  done
  awk -v t="$total" -v a="$actual_done" -v e="$estimated_done" -v u="$untimed" 'BEGIN {
    # Scaled by the finished steps once they add up to a minute of estimate.
    if (e >= 60) t = t * a / e
    steps = (split(u, x, " ") > 1 ? "steps" : "step") u
    if (u != "" && t < 60) printf ", %s not timed yet", steps
    else if (u != "") printf ", about %dm%02ds left + %s, not timed yet", int(t / 60), int(t) % 60, steps
    else printf ", about %dm%02ds left", int(t / 60), int(t) % 60 }'
}

# `./run.sh quick`: the whole loop on grasping alone, in minutes, into runs/quick (its own store):
# self-learning over the expert (40 trials), 10 demonstrations, a 2-epoch BC policy, its
# evaluation on 5 episodes and the report. A first look, not the paper's figures.
if [ "$job" = quick ]; then
  mkdir -p runs/quick
  step 1 5 "self-learning over the scripted expert, 40 trials (experiments/quick_self_learning.yaml)"
  "$AQUABOT" run experiments/quick_self_learning.yaml
  step 2 5 "10 demonstrations of the expert (runs/quick/grasping.db)"
  "$AQUABOT" demos collect --task tasks/grasping.yaml --episodes 10 --out runs/quick/grasping.db
  step 3 5 "behaviour cloning, 2 epochs (runs/quick/grasping.safetensors)"
  if [ ! -f runs/quick/grasping.safetensors ]; then
    "$AQUABOT" train --task tasks/grasping.yaml --dataset runs/quick/grasping.db --epochs 2 \
      --out runs/quick/grasping.partial.safetensors
    mv runs/quick/grasping.partial.safetensors runs/quick/grasping.safetensors
  fi
  step 4 5 "the BC policy at base speed, 5 episodes (experiments/quick_bc_evaluation.yaml)"
  "$AQUABOT" run experiments/quick_bc_evaluation.yaml
  step 5 5 "the report (runs/quick/report)"
  "$AQUABOT" report --db runs/quick/aquabot.db --out runs/quick/report
  step done 5 "runs/quick/report; ./run.sh alone runs the whole paper"
  exit 0
fi
# The main job, on the simulator, every result in runs/aquabot.db:
#  1. validate every shipped spec;
#  2. self-learning over the scripted expert (experiments/grasping_self_learning_expert.yaml);
#  3. behaviour cloning of grasping when no trained policy is present (bc_pipeline below):
#     collect the expert's demonstrations (runs/demos/grasping.db), train at the task's CPU
#     settings, then three DAgger rounds: that policy drives 60 episodes while the expert labels
#     them, and the policy is fine-tuned on the grown dataset; the second and third rounds drive
#     each episode at random speed gains in [0.5, 3], the self-learning box, so the policy learns
#     the states it reaches when a campaign speeds it up (runs/checkpoints/grasping.safetensors).
#     Interrupted collections are completed, not repeated; checkpoints are moved into place when
#     complete;
#  4. evaluate the BC policy (Table I) and the expert at base speed, and run the self-learning
#     campaign on the BC policy (Fig. 5, with both as reference lines);
#  5. efficiency vs motor speed of the expert (Fig. 6);
#  6. trash sorting: the object classifier from frames of held objects, the grasp policy by the
#     same pipeline, the expert and BC per category (Table II);
#  7. the action-horizon ablation on a policy trained to predict 8 actions (Table IV);
#  8. rescue retrieval by the same pipeline (Table III), and the learned grasping speed carried
#     over to sorting and rescue (Table V);
#  9. `aquabot report`: every table and figure into runs/report.
# The other decoders' columns (Diffusion Policy, ACT) are `./run.sh decoders`, after this job.
# Rerunning resumes each campaign; a campaign whose budget is met only prints its summary.

# bc_pipeline TASK NAME STAGE_TIMEOUT ROUNDS...: demos, training, then DAgger rounds, each
# written EPISODES:EPOCHS[:KINDS][@LO-HI]: the last policy drives EPISODES episodes (seeds 5000,
# 5100, ...; each stage cut at STAGE_TIMEOUT s; only objects of KINDS, e.g. toy,rock, when given,
# or with KINDS `focus` each episode's object drawn toward those the policy has failed on so far;
# with @LO-HI each episode at its own random speed gains in [LO, HI], the expert's labels at base
# speed) labelled by the expert, and is fine-tuned EPOCHS epochs on the grown dataset. Into
# runs/checkpoints/NAME.safetensors (skipped when that exists); every
# round's checkpoint is kept (NAME.roundK.safetensors), so a rerun resumes at the next round.
bc_pipeline() {
  local task=$1 name=$2 stage_timeout=$3
  shift 3
  [ -f "runs/checkpoints/$name.safetensors" ] && return 0
  local demos=runs/demos/$name.db round0=runs/checkpoints/$name.round0.safetensors
  local partial=runs/checkpoints/$name.partial.safetensors
  "$AQUABOT" demos collect --task "$task" --out "$demos"
  if [ ! -f "$round0" ]; then
    "$AQUABOT" train --task "$task" --dataset "$demos" --out "$partial"
    mv "$partial" "$round0"
  fi
  dagger_rounds "$task" "$name" "$stage_timeout" 4900 "$@"
}

# finetune_pipeline TASK NAME FROM STAGE_TIMEOUT ROUNDS...: the policy another pipeline trained
# (runs/checkpoints/FROM.safetensors) fine-tuned by DAgger rounds on TASK, written as
# bc_pipeline's (seeds 6100, 6200, ...), on a copy of FROM's dataset that the rounds grow, so
# every fine-tune sees FROM's data too; into runs/checkpoints/NAME.safetensors.
finetune_pipeline() {
  local task=$1 name=$2 from=$3 stage_timeout=$4
  shift 4
  [ -f "runs/checkpoints/$name.safetensors" ] && return 0
  if [ ! -f "runs/checkpoints/$name.round0.safetensors" ]; then
    # The copied checkpoint, last, marks the copy complete. The decoded-frame cache is
    # hard-linked, not copied: its files are named by their content and replaced, never
    # rewritten, so the two datasets' caches share the frames they have in common.
    local src=runs/demos/$from.db dst=runs/demos/$name.db
    rm -rf "$dst" "$dst-wal" "$dst-shm" "$dst.frames"
    cp "$src" "$dst"
    if [ -e "$src-wal" ]; then cp "$src-wal" "$dst-wal"; fi
    if [ -d "$src.frames" ]; then cp -rl "$src.frames" "$dst.frames"; fi
    cp "runs/checkpoints/$from.safetensors" "runs/checkpoints/$name.round0.safetensors"
  fi
  dagger_rounds "$task" "$name" "$stage_timeout" 6000 "$@"
}

# grasping_pipeline: the main job's grasping policy (step 3; the currents job starts from it).
grasping_pipeline() {
  bc_pipeline tasks/grasping.yaml grasping 25 60:4 60:4@0.5-3 60:4@0.5-3
}

# dagger_rounds TASK NAME STAGE_TIMEOUT SEED_BASE ROUNDS...: the rounds of the pipelines above,
# from runs/checkpoints/NAME.round0.safetensors on runs/demos/NAME.db; round K's episodes start
# at seed SEED_BASE + 100 K.
dagger_rounds() {
  local task=$1 name=$2 stage_timeout=$3 seed_base=$4
  shift 4
  local demos=runs/demos/$name.db prev=runs/checkpoints/$name.round0.safetensors
  local partial=runs/checkpoints/$name.partial.safetensors
  local k=0 round
  for round in "$@"; do
    k=$((k + 1))
    local next=runs/checkpoints/$name.round$k.safetensors
    local episodes epochs kind kinds=() speed=()
    # A round written ...@LO-HI drives each episode at random speed gains in [LO, HI].
    if [[ "$round" == *@* ]]; then
      speed=(--speed-gains "${round#*@}")
      speed[1]=${speed[1]/-/:}
      round=${round%@*}
    fi
    IFS=: read -r episodes epochs kind <<< "$round"
    # KINDS `focus`: each episode's object drawn toward those the policy fails on (--focus-failures).
    if [ "${kind:-}" = focus ]; then
      kinds=(--focus-failures)
    elif [ -n "${kind:-}" ]; then
      kinds=(--kind "$kind")
    fi
    if [ ! -f "$next" ]; then
      "$AQUABOT" demos collect --task "$task" --episodes "$episodes" --seed $((seed_base + 100 * k)) \
        --stage-timeout "$stage_timeout" --dagger "$prev" "${kinds[@]}" "${speed[@]}" --out "$demos"
      "$AQUABOT" train --task "$task" --dataset "$demos" --init "$prev" --epochs "$epochs" --out "$partial"
      mv "$partial" "$next"
    fi
    prev=$next
  done
  cp "$prev" "runs/checkpoints/$name.safetensors"
}

# train_decoder TASK NAME TRAIN-ARGS...: another checkpoint on the task's dataset
# (runs/demos/TASK.db), into runs/checkpoints/NAME.safetensors, skipped when that exists.
train_decoder() {
  local task=$1 name=$2
  shift 2
  local out=runs/checkpoints/$name.safetensors partial=runs/checkpoints/$name.partial.safetensors
  [ -f "$out" ] && return 0
  "$AQUABOT" train --task "tasks/$task.yaml" --dataset "runs/demos/$task.db" "$@" --out "$partial"
  mv "$partial" "$out"
}

# `./run.sh decoders`: the Diffusion Policy and ACT columns of Tables I-IV, on the datasets the
# main job grew, so after it (about as long again). Table I's decoders are each trained on the
# 100 grasping demonstrations alone (no DAgger: BC the paper's way) for the task's 12 epochs,
# seed 0: that is the MLP pipeline's round 0, whose checkpoint is the MLP's row (the same
# weights bit for bit as training it again, only the provenance's dataset hash differs). Their
# 12 epochs took 339 s for the diffusion U-Net and 318 s for ACT against the MLP's 154 s (bf16
# training, 2026-12-24).
# Diffusion Policy predicts 16 steps (the original's) and executes 8, ACT a 2 s chunk of 20.
# Sorting's and rescue's diffusion grasps train on those tasks' whole datasets, DAgger labels
# included, for the task's epochs: the MLP pipeline's data, about its number of samples.
if [ "$job" = decoders ]; then
  for t in grasping trash_sorting rescue_retrieval; do
    if [ ! -f "runs/checkpoints/$t.safetensors" ]; then
      echo "run.sh decoders: runs/checkpoints/$t.safetensors is missing; ./run.sh (the main job) trains it and the dataset the decoders learn from" >&2
      exit 1
    fi
  done
  step 1 4 "Table I's decoders on the grasping demonstrations, and Table IV's Diffusion Policy column"
  if [ ! -f runs/checkpoints/grasping_demos_mlp.safetensors ]; then
    cp runs/checkpoints/grasping.round0.safetensors runs/checkpoints/grasping_demos_mlp.safetensors
  fi
  demos_only=(--demonstrations-only)
  train_decoder grasping grasping_demos_diffusion "${demos_only[@]}" --decoder diffusion --action-horizon 16
  train_decoder grasping grasping_demos_act "${demos_only[@]}" --decoder act --action-horizon 20
  train_decoder grasping grasping_demos_diffusion_continuous "${demos_only[@]}" --decoder diffusion \
    --action-horizon 16 --gripper continuous
  "$AQUABOT" run experiments/decoder_comparison.yaml
  "$AQUABOT" run experiments/decoder_gripper.yaml
  "$AQUABOT" run experiments/action_horizon_ablation_dp.yaml
  step 2 4 "a Diffusion Policy grasp for trash sorting (Table II)"
  train_decoder trash_sorting trash_sorting_diffusion --decoder diffusion --action-horizon 16
  "$AQUABOT" run experiments/sorting_evaluation_dp.yaml
  step 3 4 "a Diffusion Policy for rescue retrieval (Table III)"
  train_decoder rescue_retrieval rescue_retrieval_diffusion --decoder diffusion --action-horizon 16
  "$AQUABOT" run experiments/rescue_evaluation_dp.yaml
  step 4 4 "the report (runs/report)"
  "$AQUABOT" report --db runs/aquabot.db --out runs/report
  step done 4 "every table and figure in runs/report, with the decoders' columns"
  exit 0
fi

# `./run.sh currents`: grasping in moving water (issue "Water that moves"), into runs/aquabot.db:
# the scripted expert in a steady 0.15 m/s cross current; the main job's grasping policy (its
# pipeline is run first when it has not been) fine-tuned by three DAgger rounds on
# tasks/grasping_current_randomised.yaml, whose episodes each draw a cross current of 0-0.15 m/s,
# the second at random speed gains as the main pipeline's; then that policy and the calm-water
# one it came from, each in the 0.15 m/s current and in grasping's calm, 100 episodes on the
# same seeds. (After two rounds the policy grasped 73/100 in the current, after three 84/100:
# see the README.)
if [ "$job" = currents ]; then
  step 1 4 "the scripted expert in a 0.15 m/s cross current (experiments/grasping_current_expert.yaml)"
  "$AQUABOT" run experiments/grasping_current_expert.yaml
  step 2 4 "grasping's BC policy, if the main job has not trained it yet (runs/checkpoints/grasping.safetensors)"
  grasping_pipeline
  step 3 4 "that policy fine-tuned by three DAgger rounds in randomised currents"
  finetune_pipeline tasks/grasping_current_randomised.yaml grasping_current_randomised grasping 25 60:4 60:4@0.5-3 60:4
  step 4 4 "both policies in the 0.15 m/s current and in calm water (experiments/currents_*.yaml)"
  for f in currents_randomised_in_current currents_still_in_current currents_randomised_in_calm currents_still_in_calm; do
    "$AQUABOT" run "experiments/$f.yaml"
  done
  step done 4 "the evaluations in runs/aquabot.db (aquabot sql --db runs/aquabot.db)"
  exit 0
fi

step 1 9 "validate every shipped spec"
"$AQUABOT" validate tasks/*.yaml experiments/*.yaml rigs/*.yaml
step 2 9 "self-learning over the scripted expert (Fig. 5's expert campaign)"
"$AQUABOT" run experiments/grasping_self_learning_expert.yaml
step 3 9 "behaviour cloning of grasping: demonstrations, training, three DAgger rounds"
grasping_pipeline
step 4 9 "the BC policy's evaluation (Table I) and its self-learning campaign (Fig. 5)"
"$AQUABOT" run experiments/bc_evaluation.yaml
"$AQUABOT" run experiments/grasping_expert_baseline.yaml
"$AQUABOT" run experiments/grasping_self_learning.yaml
step 5 9 "efficiency vs motor speed (Fig. 6)"
"$AQUABOT" run experiments/speed_sweep.yaml

step 6 9 "trash sorting: the classifier, the grasp policy, the evaluations (Table II)"

if [ ! -f runs/checkpoints/trash_classifier.safetensors ]; then
  [ -d runs/classifier/trash_sorting ] || "$AQUABOT" classifier collect --task tasks/trash_sorting.yaml \
    --out runs/classifier/trash_sorting
  "$AQUABOT" classifier train --data runs/classifier/trash_sorting --out runs/checkpoints/trash_classifier.safetensors
fi
# Sorting's 18 objects take more rounds: after rounds 2, 3 and 4 the policy sorted 21/30, 24/30
# and 27/30 evaluation episodes (toy 5, 6, 9 of 10); round 4 drives toys and rocks only.
bc_pipeline tasks/trash_sorting.yaml trash_sorting 25 60:4 60:3 60:2 60:2:toy,rock
"$AQUABOT" run experiments/sorting_expert_baseline.yaml
"$AQUABOT" run experiments/sorting_evaluation.yaml

step 7 9 "the action-horizon ablation (Table IV)"
train_decoder grasping grasping_ah8 --action-horizon 8 --epochs 6
"$AQUABOT" run experiments/action_horizon_ablation.yaml

# Rescue retrieval: its drag alone takes the expert about 30 s, so DAgger stages run 45 s; its
# episodes are long (~450 samples each), so fewer DAgger episodes and epochs.
step 8 9 "rescue retrieval (Table III) and the speed transfer (Table V)"
bc_pipeline tasks/rescue_retrieval.yaml rescue_retrieval 45 30:2
"$AQUABOT" run experiments/rescue_evaluation.yaml
"$AQUABOT" run experiments/speed_transfer.yaml
step 9 9 "the report (runs/report)"
"$AQUABOT" report --db runs/aquabot.db --out runs/report
step done 9 "every table and figure in runs/report; ./run.sh decoders adds the Diffusion Policy and ACT columns"

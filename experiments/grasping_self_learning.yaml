# yaml-language-server: $schema=../schema/experiment.schema.json
# The paper's self-learning protocol on the behaviour-cloned grasping policy: 120 episodes,
# speed gains uniform in [0.5, 3] on surge, sway, heave, yaw and pitch, epsilon-greedy (20 random
# trials, then 10 %) over the default surrogate, which models the chance of success apart from the
# time given success (`failure_aware`; `variant: paper` is the paper's 3-layer MLP, hidden 512,
# AdamW lr 0.01 wd 0.1, Huber, 1000 iterations, batch 8). The campaign ends by recording its
# recommended speed vector and confirming it: 20 episodes there and 20 at base speed, paired on
# fresh seeds.
name: grasping_self_learning
description: Self-learning of the speed vector over the BC grasping policy (paper Fig. 5).
kind: self_learning
task: ../tasks/grasping.yaml
episodes: 120
seed: 1
store: ../runs/aquabot.db
policy: {kind: bc, checkpoint: ../runs/checkpoints/grasping.safetensors, cameras: [top, front], obs_horizon: 2, action_horizon: 1}
parameters:
  - {name: surge, low: 0.5, high: 3.0}
  - {name: sway, low: 0.5, high: 3.0}
  - {name: heave, low: 0.5, high: 3.0}
  - {name: yaw, low: 0.5, high: 3.0}
  - {name: pitch, low: 0.5, high: 3.0}
exploration: {initial_random: 20, epsilon: 0.1, schedule: fixed}
surrogate: {variant: failure_aware}
confirm: {episodes: 20}

#!/usr/bin/env bash
# `aquabot bench train` before and after issue 24: the binary of fab0eed (the training default
# the issue found: fp32 on NCHW frames, libtorch's Adam) against this checkout's, each run as its
# own process, in turn (before, after, before, ...), so that the host's drift falls on both alike.
# Prints each pair's MLP samples per second (forward, backward and update; the batch's making not
# counted) with the run's reference GFLOP/s, then the median of the pairs' ratios.
#
#   scripts/bench_train_before_after.sh [PAIRS=8] [STEPS=40]
#
# The first call builds fab0eed's aquabot-full in target/before-issue24 (a git worktree and its
# own target folder: about 9 minutes on 2 cores); needs a full clone (fab0eed in its history).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
source scripts/bootstrap.sh
PAIRS="${1:-8}"
STEPS="${2:-40}"
BEFORE=fab0eed
TREE="$ROOT/target/before-issue24"
if [ ! -x "$TREE/target/release/aquabot-full" ]; then
  [ -d "$TREE" ] || git worktree add --detach "$TREE" "$BEFORE"
  (cd "$TREE" && CARGO_TARGET_DIR="$TREE/target" cargo build --release --quiet --bin aquabot-full)
fi
OUT="$(mktemp)"
trap 'rm -f "$OUT"' EXIT
for _ in $(seq 1 "$PAIRS"); do
  for side in before after; do
    if [ "$side" = before ]; then bin="$TREE/target/release/aquabot-full"; else bin=./target/release/aquabot-full; fi
    echo "$side $("$bin" bench train --task tasks/grasping.yaml --json --steps "$STEPS" | tail -1)" >>"$OUT"
  done
done
python3 - "$OUT" <<'EOF'
import json, statistics, sys
runs = [line.split(" ", 1) for line in open(sys.argv[1])]
before = [json.loads(j) for side, j in runs if side == "before"]
after = [json.loads(j) for side, j in runs if side == "after"]
ratios = []
for i, (b, a) in enumerate(zip(before, after), 1):
    sb, sa = b["decoders"]["mlp"]["samples_per_s"], a["decoders"]["mlp"]["samples_per_s"]
    ratios.append(sa / sb)
    print(f"pair {i}: before {sb:.1f} samples/s (reference {b['reference_gflops']:.0f} GFLOP/s), "
          f"after {sa:.1f} ({a['precision']}, reference {a['reference_gflops']:.0f}): {sa / sb:.2f}x")
print(f"median of {len(ratios)} pairs: {statistics.median(ratios):.2f}x "
      f"(min {min(ratios):.2f}, max {max(ratios):.2f})")
EOF

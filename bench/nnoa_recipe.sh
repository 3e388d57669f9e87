#!/usr/bin/env bash
# The optical-flow system at the paper's scale, end to end, for one flow backend: the
# commands behind the closed-loop NNOA figures (README, docs/measured.md), in order.
#
#   bash bench/nnoa_recipe.sh [lk|dis] [OUT] [WORLD_SEED]
#
# 1. the VFF expert collects 90,000 training + 17,000 test samples in `office`;
# 2. the faithful NNOA learns from them (the paper's network, expert data only);
# 3. aggregation round 1: that network drives, the expert labels (20,000 samples);
# 4. the faithful NNOA with round 1 weighted 3 to 1, and a recovery NNOA with it at 4.5;
# 5. aggregation round 3: that recovery NNOA drives (three votes), the expert labels;
#    a recovery NNOA on the expert set and round 3; round 4 driven by it; the recovery
#    NNOA on the expert set and rounds 3-4, each of their samples weighted 4.5;
# 7. 50 closed-loop trials of 60 s in `office` and in the unseen `lab`, every policy from the
#    same starts: the expert with and without its fail-safe beside the three networks.
# DIS runs in under an hour on two cores, LK in about two and a half (its flow costs about 9 ms a
# camera and step).
set -euo pipefail
BACKEND=${1:-dis}
OUT=${2:-visavoid-flow-$BACKEND}
WORLD_SEED=${3:-500}
case $BACKEND in lk|dis) ;; *) echo "backend must be lk or dis, got '$BACKEND'" >&2; exit 2;; esac
export MUJOCO_GL=${MUJOCO_GL:-egl}
M=$OUT/models

visavoid collect --out "$OUT" --train-samples 90000 --test-samples 17000 --backend "$BACKEND"
visavoid train nnoa --data "$OUT" --out "$M/nnoa"
visavoid collect --out "$OUT/d1" --train-samples 20000 --test-samples 0 --backend "$BACKEND" \
  --seed 11 --driver "$M/nnoa"
visavoid train nnoa --data "$OUT" --extra "$OUT/d1" --extra-weight 3 --out "$M/d1w3"
visavoid train nnoa --data "$OUT" --extra "$OUT/d1" --extra-weight 4.5 --recovery --out "$M/r1w"
# the recovery models drive with 3 consecutive votes (saved with each: MODEL.policy.json)
visavoid configure "$M/r1w" --policy.recovery_votes 3
visavoid collect --out "$OUT/d3" --train-samples 20000 --test-samples 0 --backend "$BACKEND" \
  --seed 13 --driver "$M/r1w"
visavoid train nnoa --data "$OUT" --extra "$OUT/d3" --extra-weight 4.5 --recovery --out "$M/r3"
visavoid configure "$M/r3" --policy.recovery_votes 3
visavoid collect --out "$OUT/d4" --train-samples 20000 --test-samples 0 --backend "$BACKEND" \
  --seed 14 --driver "$M/r3"
visavoid train nnoa --data "$OUT" --extra "$OUT/d3,$OUT/d4" --extra-weight 4.5 --recovery \
  --out "$M/r34"
visavoid configure "$M/r34" --policy.recovery_votes 3
for world in office lab; do
  visavoid evaluate --policies "vff,vff-nofailsafe,nnoa-paper=$M/nnoa,d1w3=$M/d1w3,r34=$M/r34" \
    --world "$world" --world-seed "$WORLD_SEED" --trials 50 --out "$OUT/eval-$world"
done

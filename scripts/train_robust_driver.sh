#!/usr/bin/env bash
# The recipe of the shipped `pretrained-robust` driver (drivesim_cli/pretrained/README.md), as one command:
#
#     bash scripts/train_robust_driver.sh [OUT]        # default OUT: runs/robust; about an hour on 2 cores
#
# 1. five DAgger students of the reference driver (seeds 0-4), JOBS at a time (default 2: one a core);
# 2. one student of their mean action (--imitate-teacher, seed 1): OUT/driver/imitation.pt is the driver.
# Each run's log is OUT/<run>.log. IMITATE_STEPS and IMITATE_ROUNDS (default 1000000 and 10) shrink it
# for a try; the shipped driver is the default's. TRAIN_ARGS are added to every run (e.g.
# "--imitate-keep-rounds": each round's student, the recipe's budget curve in one run); TEACHER_ARGS only
# to the five teachers' (the reference driver's labels: e.g. "--imitate-box-side keep"); DISTILL_ARGS only
# to the distillation's (default "--set hidden_sizes=[384,384]", the driver's own network; "" keeps 256x256).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

OUT=${1:-runs/robust}
export OUT
export IMITATE_STEPS=${IMITATE_STEPS:-1000000} IMITATE_ROUNDS=${IMITATE_ROUNDS:-10}
export DRIVESIM=${DRIVESIM:-.venv/bin/drivesim}
JOBS=${JOBS:-2}
# the driver's own network is larger than its teachers' (384x384, under 1 MB): it fits their mean more closely
export TRAIN_ARGS=${TRAIN_ARGS:-} TEACHER_ARGS=${TEACHER_ARGS:-} DISTILL_ARGS=${DISTILL_ARGS---set hidden_sizes=[384,384]}
# WORLD (the --env-kwargs of every run) may be given to try another world
export WORLD=${WORLD:-'{"randomize": {"base": "full", "track_scale": [0.6, 1.2], "stopped_in_lane": 0.5, "traffic_behaviour": {"calm": 6, "aggressive": 3, "stopped": 2}}, "observe_motion": true, "ray_hit_info": true, "observe_grip": true, "num_rays": 64, "observe_route": true, "observe_objects": 4, "object_range": 90.0, "observe_width": true, "track_generator": {"random": 3, "switchback": 1}}'}

if [[ -e "$OUT" ]] && [[ -n "$(ls -A "$OUT")" ]]; then
    echo "train_robust_driver: $OUT is not empty; give a new directory" >&2
    exit 2
fi
mkdir -p "$OUT"

# one DAgger run: imitate SEED NAME [--imitate-teacher CKPTS]
imitate() {
    local seed=$1 name=$2
    shift 2
    local start=$SECONDS
    echo "train_robust_driver: $name (seed $seed) started; its log: $OUT/$name.log" >&2
    if ! "$DRIVESIM" train --env drivesim/RandomTrack-v0 --algo hybrid --seed "$seed" --steps 1024 \
        --config drivesim_cli/pretrained/robust-config.toml --env-kwargs "$WORLD" \
        --imitate "$IMITATE_STEPS" --imitate-rounds "$IMITATE_ROUNDS" $TRAIN_ARGS "$@" \
        --no-progress --no-tensorboard --out "$OUT/$name" > "$OUT/$name.log" 2>&1; then
        echo "train_robust_driver: $name failed; the end of $OUT/$name.log:" >&2
        tail -n 5 "$OUT/$name.log" >&2
        return 1
    fi
    echo "train_robust_driver: $name done in $((SECONDS - start)) s" >&2
}
export -f imitate

start=$SECONDS
if ! printf '%s\n' 0 1 2 3 4 | xargs -P "$JOBS" -I{} bash -c 'imitate {} teacher-seed{} $TEACHER_ARGS'; then
    echo "train_robust_driver: a teacher failed (above); the distillation needs all five" >&2
    exit 1
fi
teachers=$(printf "$OUT/teacher-seed%s/imitation.pt," 0 1 2 3 4)
imitate 1 driver --imitate-teacher "${teachers%,}" $DISTILL_ARGS
echo "train_robust_driver: $OUT/driver/imitation.pt in $((SECONDS - start)) s; judge it with" >&2
echo "  .venv/bin/python bench/robust_driver.py --checkpoint $OUT/driver/imitation.pt --tracks 100 --workers 2 --env-kwargs '{\"observe_motion\": true, \"ray_hit_info\": true, \"observe_grip\": true, \"num_rays\": 64, \"observe_route\": true, \"observe_objects\": 4, \"object_range\": 90.0, \"observe_width\": true}'" >&2

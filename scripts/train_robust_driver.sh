#!/usr/bin/env bash
# The recipe of the shipped `pretrained` driver (drivesim_cli/pretrained/README.md), as one command:
#
#     bash scripts/train_robust_driver.sh [OUT]        # default OUT: runs/robust; about 1 h 50 min on 2 cores
#
# 1. ten DAgger students of the reference driver, JOBS at a time (default 2: one a core): five (teacher-seed0-4)
#    in TEACHER_WORLD (more traffic, more of it stopped, slalom boxes) and five (teacher2-seed0-4) in TEACHER2_WORLD
#    (default: WORLD), both with labels 2 % faster than the reference that lap times are judged against, passing a
#    car on the left as decided from the present state, and braking behind one no harder than for a corner
#    (TEACHER_ARGS, TEACHER2_ARGS); every run reads the reference's planned move past the car ahead (observe_pass_plan);
# 2. one student of the ten's mean action (--imitate-teacher, seed 1) in DISTILL_WORLD (default: TEACHER_WORLD, where
#    the hazards are): OUT/driver/imitation.pt is the driver.
# TEACHER2_WORLD=none keeps to the first five.
# Each run's log is OUT/<run>.log. IMITATE_STEPS and IMITATE_ROUNDS (default 1000000 and 10) shrink it
# for a try; the shipped driver is the default's. TRAIN_ARGS are added to every run (e.g.
# "--imitate-keep-rounds": each round's student, the recipe's budget curve in one run); TEACHER_ARGS only
# to the first five teachers' (the reference driver's labels: default LABELS below), TEACHER2_ARGS (default LABELS
# too) only to the second five's; DISTILL_ARGS only to the distillation's (default
# "--set hidden_sizes=[384,384]", the driver's own network; "" keeps 256x256). TEACHER_SEEDS (default "0 1 2 3 4")
# are each set's teacher seeds: fewer for a try.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

OUT=${1:-runs/robust}
export OUT
export IMITATE_STEPS=${IMITATE_STEPS:-1000000} IMITATE_ROUNDS=${IMITATE_ROUNDS:-10}
export DRIVESIM=${DRIVESIM:-.venv/bin/drivesim}
JOBS=${JOBS:-2}
TEACHER_SEEDS=${TEACHER_SEEDS:-0 1 2 3 4}
# the labels of both sets: the faster pace, the left side and the memoryless pass, the IDM's braking held to a corner's
# ("" for either: the reference driver's labels as it drives)
LABELS="--imitate-pace 0.8,0.6 --imitate-pass-side left --imitate-pass-line memoryless --imitate-car-braking held"
export TRAIN_ARGS=${TRAIN_ARGS:-} TEACHER_ARGS=${TEACHER_ARGS-$LABELS} TEACHER2_ARGS=${TEACHER2_ARGS-$LABELS}
# the driver's own network is larger than its teachers' (384x384, under 1 MB): it fits their mean more closely
export DISTILL_ARGS=${DISTILL_ARGS---set hidden_sizes=[384,384]}
# WORLD (the --env-kwargs of the second five teachers) may be given to try another world:
# randomize="full" on tracks 0.6-1.2x as long and 0.6-1.4x as wide, boxes clustered in one stretch half the time, a
# car broken down in its lane half the time, switchbacks and fast circuits among the tracks
export WORLD=${WORLD:-'{"randomize": {"base": "full", "track_scale": [0.6, 1.2], "stopped_in_lane": 0.5, "traffic_behaviour": {"calm": 6, "aggressive": 3, "stopped": 2}, "obstacle_cluster": 0.5, "width_scale": [0.6, 1.4]}, "observe_motion": true, "ray_hit_info": true, "observe_grip": true, "num_rays": 64, "observe_route": true, "observe_objects": 4, "track_generator": {"random": 6, "switchback": 2, "fast": 1}, "object_range": 90.0, "observe_width": true, "observe_pass_plan": true}'}
# the first five teachers' world: WORLD's, with where the hazards are more often: 2-5 cars at 6-16 m/s, a car broken
# down in its lane 8 times in 10, a slalom of boxes 3 times in 10
export TEACHER_WORLD=${TEACHER_WORLD:-'{"randomize": {"base": "full", "track_scale": [0.6, 1.2], "stopped_in_lane": 0.8, "traffic_behaviour": {"calm": 6, "aggressive": 3, "stopped": 3}, "obstacle_cluster": 0.5, "width_scale": [0.6, 1.4], "obstacle_slalom": 0.3, "traffic": [2, 5], "traffic_speed": [6, 16]}, "observe_motion": true, "ray_hit_info": true, "observe_grip": true, "num_rays": 64, "observe_route": true, "observe_objects": 4, "track_generator": {"random": 6, "switchback": 2, "fast": 1}, "object_range": 90.0, "observe_width": true, "observe_pass_plan": true}'}
export TEACHER2_WORLD=${TEACHER2_WORLD:-$WORLD}
# the distillation's world: the first five's, where its student meets the slaloms and stopped cars its teachers know
export DISTILL_WORLD=${DISTILL_WORLD:-$TEACHER_WORLD}

if [[ -e "$OUT" ]] && [[ -n "$(ls -A "$OUT")" ]]; then
    echo "train_robust_driver: $OUT is not empty; give a new directory" >&2
    exit 2
fi
mkdir -p "$OUT"
# the driver's readings (DISTILL_WORLD's observation settings), which the judging envs must give it: read now, so
# that a world drivesim cannot read stops the script before hours of training, not after them
readings=$("$(dirname "$DRIVESIM")/python" -c 'import json, sys; from drivesim import observation_settings
print(json.dumps(observation_settings(json.loads(sys.argv[1]))))' "$DISTILL_WORLD")

# one DAgger run: imitate SEED NAME WORLD [--imitate-teacher CKPTS]
imitate() {
    local seed=$1 name=$2 world=$3
    shift 3
    local start=$SECONDS
    echo "train_robust_driver: $name (seed $seed) started; its log: $OUT/$name.log" >&2
    if ! "$DRIVESIM" train --env drivesim/RandomTrack-v0 --algo hybrid --seed "$seed" --steps 1024 \
        --config drivesim_cli/pretrained/robust-config.toml --env-kwargs "$world" \
        --imitate "$IMITATE_STEPS" --imitate-rounds "$IMITATE_ROUNDS" $TRAIN_ARGS "$@" \
        --no-progress --no-tensorboard --out "$OUT/$name" > "$OUT/$name.log" 2>&1; then
        echo "train_robust_driver: $name failed; the end of $OUT/$name.log:" >&2
        tail -n 5 "$OUT/$name.log" >&2
        return 1
    fi
    echo "train_robust_driver: $name done in $((SECONDS - start)) s" >&2
}
export -f imitate

# one line a teacher: SET SEED, SET 1 in TEACHER_WORLD with TEACHER_ARGS, SET 2 in TEACHER2_WORLD with TEACHER2_ARGS
teacher() {
    if [[ $1 == 1 ]]; then
        imitate "$2" "teacher-seed$2" "$TEACHER_WORLD" $TEACHER_ARGS
    else
        imitate "$2" "teacher2-seed$2" "$TEACHER2_WORLD" $TEACHER2_ARGS
    fi
}
export -f teacher

start=$SECONDS
sets=1
[[ "$TEACHER2_WORLD" != none ]] && sets="1 2"
jobs=$(for set in $sets; do printf "$set %s\n" $TEACHER_SEEDS; done)
if ! printf '%s\n' "$jobs" | xargs -P "$JOBS" -L 1 bash -c 'teacher "$@"' _; then
    echo "train_robust_driver: a teacher failed (above); the distillation needs all of them" >&2
    exit 1
fi
# the teachers in a fixed order (the mean's floats depend on it): the first five, then the second five
teachers=$(printf "$OUT/teacher-seed%s/imitation.pt," $TEACHER_SEEDS)
[[ "$TEACHER2_WORLD" != none ]] && teachers+=$(printf "$OUT/teacher2-seed%s/imitation.pt," $TEACHER_SEEDS)
imitate 1 driver "$DISTILL_WORLD" --imitate-teacher "${teachers%,}" $DISTILL_ARGS
echo "train_robust_driver: $OUT/driver/imitation.pt in $((SECONDS - start)) s; judge it with" >&2
echo "  .venv/bin/python bench/robust_driver.py --checkpoint $OUT/driver/imitation.pt --tracks 100 --workers 2 --env-kwargs '$readings'" >&2

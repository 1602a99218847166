#!/usr/bin/env bash
# The rough-terrain training, one run of a --resume chain per device call:
#
#   bash benchmarks/rough_train.sh TIME_LIMIT_S [extra train args...]    # on the GPU machine
#
# The chain's one full train state is $FROM (default checkpoints/train_state/rl2ac_a1_rough): a
# link on a machine without runs/rough/checkpoints copies it to runs/rough and resumes; a warm
# machine's own runs/rough is resumed first. With FROM=none, or no checkpoint in $FROM, the link
# warm-starts from the flat run's full state ($INIT, default checkpoints/train_state/rl2ac_a1_paper,
# the paper-scale run). After each link, unpack $OUT/rough.tgz and move runs/rough (without
# tensorboard/) over $FROM. Both with the legged_gym curriculum on the
# $TERRAIN grid (default mixed_stairs: "mixed" with two columns each of stairs up and down, 57%
# stairs as legged_gym's A1 mix; the CPU chain ran on "mixed" and stalled on the stairs). The
# robots' tiles (level, column) are in each checkpoint since 2026-12-18 (train/curriculum_state.py):
# a resumed link puts every robot back on its tile, resampled to the link's robot count; an older
# checkpoint (the CPU chain's iteration 3000) has none, and its robots are drawn anew from
# [0, $INIT_LEVEL] (default 5). On the stairs columns the commands are forward, vx in $STAIRS_X
# (default "0.3 1"), vy in $STAIRS_Y (default "-0.3 0.3"): on ±1 everywhere the blind policy learnt
# to climb backward, not forward (docs/studies/rough_terrain.md). The contact solve
# takes $SOLVER_ITERS (default 10) Newton iterations: with the legged_gym physics' 5 it is not
# converged on stairs, and the same policy climbs half as well (docs/studies/rough_terrain.md). The
# rest is the shipped chain's recipe, not the trainer's defaults: line search $LS_ITERS (default 5),
# $NUM_ENVS (default 8192) robots, $MINIBATCHES (default 4) minibatches, float32 networks. Later runs
# --resume runs/rough. $OUT/log_rough: the trainer's console stamped "[Ns]" since the
# script started;# $OUT/rough.tgz: the run folder, tarred every 60 s and at the end; then eval.terrain_walk
# on it (TERRAIN_S seconds at most, default 150, 0 skips it; 256 robots; TERRAIN_CONDITIONS, default the three terrain
# checks: stairs_up rough flat) into $OUT/terrain_walk.json.
set -u
limit=${1:?usage: rough_train.sh TIME_LIMIT_S [extra train args]}; shift
out=${OUT:?set OUT to the folder whose files come back}
init=${INIT:-checkpoints/train_state/rl2ac_a1_paper}
from=${FROM:-checkpoints/train_state/rl2ac_a1_rough}
export PYTHONUNBUFFERED=1 TQDM_DISABLE=1
if [ ! -d runs/rough/checkpoints ] && [ -d "$from/checkpoints" ]; then rm -rf runs/rough; mkdir -p runs; cp -r "$from" runs/rough; fi
if [ -d runs/rough/checkpoints ]; then start_from=(--resume); else rm -rf runs/rough; start_from=(--init-from "$init"); fi
(while sleep 60; do tar czf /tmp/rough.tgz runs/rough 2>/dev/null && cp /tmp/rough.tgz "$out/rough.tgz"; done) & t=$!
start=$(date +%s)
timeout $((limit + 90)) python -m train --output-dir runs/rough "${start_from[@]}" --terrain "${TERRAIN:-mixed_stairs}" \
  --time-limit-s "$limit" --eval-interval "${EVAL:-25}" --keep-checkpoints 1 \
  --env.reward.tracking-sigma 0.1 --env.terrain.curriculum --env.terrain.curriculum-init-level "${INIT_LEVEL:-5}" \
  --env.commands.stairs-x ${STAIRS_X:-0.3 1} --env.commands.stairs-y ${STAIRS_Y:--0.3 0.3} \
  --env.sim.solver-iterations "${SOLVER_ITERS:-10}" --env.sim.ls-iterations "${LS_ITERS:-5}" \
  --num-envs "${NUM_ENVS:-8192}" --ppo.num-minibatches "${MINIBATCHES:-4}" --ppo.network-dtype float32 \
  "$@" 2>&1 | grep --line-buffered -v -i warp \
  | while IFS= read -r line; do echo "[$(( $(date +%s) - start ))s] $line"; done > "$out/log_rough"
kill $t
tar czf "$out/rough.tgz" runs/rough
grep "^\[" "$out/log_rough" | grep -E " it |time limit|error" | tail -n 12
[ "${TERRAIN_S:-150}" = 0 ] && exit 0
# shellcheck disable=SC2086 # TERRAIN_CONDITIONS is a list
timeout "${TERRAIN_S:-150}" python -m eval.terrain_walk --checkpoint runs/rough --num-robots 256 \
  --conditions ${TERRAIN_CONDITIONS:-stairs_up rough flat} --out "$out/terrain_walk.json" 2>&1 | grep -v -i warp > "$out/log_terrain_walk"
grep -E "^(stairs|rough|flat|slope)" "$out/log_terrain_walk"

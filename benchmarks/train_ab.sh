#!/usr/bin/env bash
# Two training runs side by side on one GPU (each with 45% of its memory), for an A/B within one
# device call: runs/a (the actor sees the CENet's v-hat, the paper's) and runs/b (the same with
# --ppo.oracle-velocity). Both at the trainer's default physics (--physics legged_gym: 5 ms x 4,
# 5 Newton iterations).
#
#   bash benchmarks/train_ab.sh TIME_LIMIT_S [extra train args...]    # on the GPU machine
#
# Logs go to $OUT/log_{a,b}; the run folders are tarred to $OUT/{a,b}.tgz every 100 s and at the
# end (a machine taken back mid-run still returns the last tarball). Resume a run with
# `python -m train --output-dir runs/a --resume ...` after untarring it.
#
# FROM=checkpoints/train_state/rl2ac_a1_paper makes runs/a a copy of that run folder and
# resumes it (a warm start against the fresh oracle run b).
#
# A_ARGS="--env.reward.tracking-sigma 0.1" adds flags to run a only.
#
# B_ARGS="--num-envs 1024" replaces run b's extra flags (default: --ppo.oracle-velocity), e.g. for a
# fresh run of the paper's actor that measures time-to-walk from scratch.
#
# WALK_S=90 (default 0: skip) then runs eval.walk on both final checkpoints at the 1 ms
# physics the sweeps use (nominal and Table II robots, command 0.5 m/s), in parallel, each cut at
# WALK_S seconds: $OUT/walk_{a,b}.json, the 5 ms -> 1 ms transfer check in the same call.
# WALK_CONDITIONS="vx05 vx02 yaw05 vx05_randomized" (eval.walk's names) picks the conditions.
set -u
limit=${1:?usage: train_ab.sh TIME_LIMIT_S [extra train args]}; shift
out=${OUT:?set OUT to the folder whose files come back}
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.45 PYTHONUNBUFFERED=1 TQDM_DISABLE=1
common=(--time-limit-s "$limit" --eval-interval 25 --keep-checkpoints 1 "$@")
resume_a=()
if [ -n "${FROM:-}" ]; then
  [ -d "$FROM/checkpoints" ] || { echo "FROM=$FROM holds no checkpoints/ folder" >&2; exit 2; }
  mkdir -p runs && rm -rf runs/a && cp -r "$FROM" runs/a && resume_a=(--resume)
fi
read -r -a a_args <<< "${A_ARGS:-}"
(timeout $((limit + 70)) python -m train --output-dir runs/a "${resume_a[@]}" "${a_args[@]}" "${common[@]}" 2>&1 | grep -v -i warp > "$out/log_a") & a=$!
read -r -a b_args <<< "${B_ARGS---ppo.oracle-velocity}"
(timeout $((limit + 70)) python -m train --output-dir runs/b "${b_args[@]}" "${common[@]}" 2>&1 | grep -v -i warp > "$out/log_b") & b=$!
(while sleep 100; do for r in a b; do tar czf "/tmp/$r.tgz" "runs/$r" 2>/dev/null && cp "/tmp/$r.tgz" "$out/$r.tgz"; done; done) & t=$!
wait $a $b; kill $t
for r in a b; do tar czf "$out/$r.tgz" "runs/$r"; done
walk_s=${WALK_S:-0}
if [ "$walk_s" -gt 0 ]; then
  for r in a b; do
    (timeout "$walk_s" python -m eval.walk --checkpoint "runs/$r" --num-robots 256 --seconds 10 \
       --conditions ${WALK_CONDITIONS:-vx05 vx05_randomized} --out "$out/walk_$r.json" 2>&1 | grep -v -i warp > "$out/log_walk_$r") &
  done
  wait
fi
tail -n 6 "$out/log_a" "$out/log_b"

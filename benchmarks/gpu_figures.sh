#!/usr/bin/env bash
# The GPU figures of the env step, the sweeps' loop and the rollout gradient, in one device call, each part cut at its own limit
# so one slow part leaves the others' JSON (env_step writes after each robots x terrain part):
#   env_step: PD and RL2AC, flat and rough terrain, 4096 and 16384 robots, PD with feet-only
#             contacts, and PD with the 10 Newton iterations the stairs need, at 1 ms x 20 and at training's 5 ms x 4
#   sweep:    policy + RL2AC in the loop vs raw mjx.step, 4096 robots, shipped policy
#   tune_grad: memory and time per gradient, 256 robots x 5 s, jax.checkpoint'ed
#
#   bash benchmarks/gpu_figures.sh    # on the GPU machine, after the wheel install line
#
# $OUT/{env_step,sweep,tune_grad}.json and $OUT/log_{env_step,sweep,tune_grad}. ENV_S, SWEEP_S and
# TUNE_S (defaults 260, 120, 200) are the parts' limits in seconds.
set -u
out=${OUT:?set OUT to the folder whose files come back}
export PYTHONUNBUFFERED=1 TQDM_DISABLE=1
part() {  # name limit_s module args...
  local name=$1 limit=$2; shift 2
  timeout "$limit" python -m "$@" --out "$out/$name.json" 2>&1 | grep -v -i warp > "$out/log_$name"
  echo "== $name (rc ${PIPESTATUS[0]})"; tail -n 12 "$out/log_$name"
}
part env_step "${ENV_S:-260}" benchmarks.env_step --terrain rough --num-robots 4096 16384 \
  --solver-iterations 10 --legged-gym-dt 10
part sweep "${SWEEP_S:-120}" benchmarks.sweep --num-robots 4096 --checkpoint checkpoints/rl2ac_a1
part tune_grad "${TUNE_S:-200}" benchmarks.tune_grad --num-robots 256 --seconds 5 --checkpoint checkpoints/rl2ac_a1

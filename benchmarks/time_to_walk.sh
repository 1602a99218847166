#!/usr/bin/env bash
# Time to walk: `python -m train` from scratch with its default settings, alone on one
# GPU, with the in-training walk check every EVAL iterations (default 10), then eval.walk at the
# sweeps' 1 ms physics on the policy of the first check that met the nominal criteria
# (--snapshot-first-walk: runs/s/first_walk; all five criteria there), else the final checkpoint.
#
#   bash benchmarks/time_to_walk.sh TIME_LIMIT_S [extra train args...]    # on the GPU machine
#
# $OUT/log_s: the trainer's console, each line stamped "[Ns]" with the seconds since the script
# started (compile included: the figure reported; grep is line-buffered so the stamps are the
# lines' own); the trainer's own "wall ...s" counts iteration time only. $OUT/s.tgz: the run folder, tarred every 60 s
# and at the end. WALK_S (default 120; four conditions need about 105 s on an H100) cuts the walk eval, 0 skips it; $OUT/walk_s.json its figures.
set -u
limit=${1:?usage: time_to_walk.sh TIME_LIMIT_S [extra train args]}; shift
out=${OUT:?set OUT to the folder whose files come back}
export PYTHONUNBUFFERED=1 TQDM_DISABLE=1
# From scratch means compiled from cold: the repo's compilation cache (.jax_cache, git-ignored, as
# benchmarks/paper_train.sh uses it) is emptied first, then filled, so a training run with the
# same settings after this one on the same machine loads its programs. RL2AC_JAX_CACHE=off: none.
unset JAX_COMPILATION_CACHE_DIR
if [ "${RL2AC_JAX_CACHE:-}" != off ]; then export RL2AC_JAX_CACHE=$PWD/.jax_cache; rm -rf .jax_cache; fi
rm -rf runs/s
(while sleep 60; do tar czf /tmp/s.tgz runs/s 2>/dev/null && cp /tmp/s.tgz "$out/s.tgz"; done) & t=$!
start=$(date +%s)
timeout $((limit + 60)) python -m train --output-dir runs/s --time-limit-s "$limit" \
  --eval-interval "${EVAL:-10}" --keep-checkpoints 1 --snapshot-first-walk "$@" 2>&1 | grep --line-buffered -v -i warp \
  | while IFS= read -r line; do echo "[$(( $(date +%s) - start ))s] $line"; done > "$out/log_s"
kill $t
tar czf "$out/s.tgz" runs/s
if [ "${WALK_S:-120}" != 0 ]; then
  policy=runs/s; if ls runs/s/first_walk/checkpoints 2>/dev/null | grep -qx '[0-9]*'; then policy=runs/s/first_walk; fi
  timeout "${WALK_S:-120}" python -m eval.walk --checkpoint "$policy" --num-robots 256 --seconds 10 \
    --conditions vx05 vx02 yaw05 vx05_randomized --out "$out/walk_s.json" 2>&1 | grep -v -i warp > "$out/log_walk_s"
fi
grep "^\[" "$out/log_s" | grep -E " it |time limit|first walk" | tail -n 12
if [ -f "$out/log_walk_s" ]; then tail -n 5 "$out/log_walk_s"; fi

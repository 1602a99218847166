#!/usr/bin/env bash
# The paper-scale flat policy (576M env steps: the paper's 8000 iterations x 3000 envs x 24),
# `python -m train` with its defaults, as a chain of --resume links, one per device call:
#
#   bash benchmarks/paper_train.sh TIME_LIMIT_S [extra train args...]    # on the GPU machine
#
# The chain's one full train state is $STATE (default checkpoints/train_state/rl2ac_a1_paper):
# copied to $RUN (default runs/paper) and resumed when it holds a checkpoint (a warm machine's own $RUN,
# left by the previous link, is resumed first), else a fresh run (seed $SEED, default 0). The trainer stops (checkpointed) once TIME_LIMIT_S of its wall time have passed,
# compile included, and keeps the policy part at about 25M, 50M, 100M, 200M and 400M env steps
# and at the end under $RUN/snapshots/<env steps>/ (--snapshot-steps). Back in $OUT:
#   log          the trainer's console, each line stamped "[Ns]" since the script started;
#   paper.tgz    $RUN with its newest full checkpoint only (--keep-checkpoints 1) and the
#                snapshots of this link, tarred every 60 s and at the end. Unpack it, move
#                $RUN/snapshots/* to checkpoints/scale/ and $RUN over $STATE. Another chain (e.g. other
#                trainer settings as extra args) takes its own STATE and RUN, so a warm machine
#                never resumes one chain from the other's run, and its snapshots a folder of their
#                own (they are named by env steps, as this chain's are).
set -u
limit=${1:?usage: paper_train.sh TIME_LIMIT_S [extra train args]}; shift
out=${OUT:?set OUT to the folder whose files come back}
state=${STATE:-checkpoints/train_state/rl2ac_a1_paper}
run=${RUN:-runs/paper}
export PYTHONUNBUFFERED=1 TQDM_DISABLE=1
export RL2AC_JAX_CACHE=${RL2AC_JAX_CACHE:-$PWD/.jax_cache}  # the next link on a warm machine loads its programs
mkdir -p "$(dirname "$run")"
if [ -d "$run/checkpoints" ]; then rm -rf "$run/snapshots"; start_from=(--resume)  # a warm machine's own
elif [ -d "$state/checkpoints" ]; then rm -rf "$run"; cp -r "$state" "$run"; rm -rf "$run/snapshots"; start_from=(--resume)
else rm -rf "$run"; start_from=(--seed "${SEED:-0}"); fi
(while sleep 60; do tar czf /tmp/paper.tgz -C "$(dirname "$run")" "$(basename "$run")" 2>/dev/null && cp /tmp/paper.tgz "$out/paper.tgz"; done) & t=$!
start=$(date +%s)
timeout $((limit + 90)) python -m train --output-dir "$run" "${start_from[@]}" \
  --num-timesteps 576000000 --time-limit-s "$limit" --keep-checkpoints 1 \
  --snapshot-steps 25000000 50000000 100000000 200000000 400000000 576000000 "$@" 2>&1 \
  | grep --line-buffered -v -i warp \
  | while IFS= read -r line; do echo "[$(( $(date +%s) - start ))s] $line"; done > "$out/log"
kill $t
tar czf "$out/paper.tgz" -C "$(dirname "$run")" "$(basename "$run")"
grep "^\[" "$out/log" | grep -E " it |time limit|snapshot|first walk|error" | tail -n 14

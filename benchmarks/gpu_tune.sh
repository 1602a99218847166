#!/usr/bin/env bash
# The tuning runs (`--experiment tune`) on the GPU, one or more per device call, each cut at its own limit:
#
#   bash benchmarks/gpu_tune.sh DISTURBANCE[@CONDITION][:LIMIT_S] ...    # on the GPU machine, after the install line
#
# e.g. `bash benchmarks/gpu_tune.sh heavy_load:560`, or `leg_torque@rf_torque_hip_mirrored:560`.
# Each is `python -m eval --experiment tune --disturbance D [--only CONDITION] --num-robots 256`
# into OUT_DIR (default results_tune, git-ignored). A run cut by its limit resumes in the next call
# from OUT_DIR/tune_D/progress.json (the grid's scores, Adam's state after every step): on a warm
# machine the folder is still there; on a fresh one, carry it back (unpack $OUT/tune.tgz here
# first and name OUT_DIR in `carry`).
# Expected on one H100 (benchmarks/RESULTS.md, 256 robots x 5 s): the grid 120 x 256 robots in one
# batched program, about a minute; one pathwise gradient 12.5 s (30 steps: about 6 min) plus 74 s
# of compile; then every iterate on 256 fixed validation robots (31 points in one batched program,
# against the grid's 120; not timed on a GPU yet); the held-out sweep under a minute. TUNE_STEPS (default 30),
# SECONDS_ (default 5) and METHOD (ad, the default, or es: the smoothed gradient, its 16
# perturbations as one 4096-robot program; into tune_D_es) pass through.
# $OUT/tune.tgz: OUT_DIR, tarred after each run; $OUT/log: the consoles.
set -u
out=${OUT:?set OUT to the folder whose files come back}
export PYTHONUNBUFFERED=1 TQDM_DISABLE=1
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-$PWD/.jax_cache}
dir=${OUT_DIR:-results_tune}
mkdir -p "$dir"
extra=(--tune-steps "${TUNE_STEPS:-30}" --tune-method "${METHOD:-ad}")
[ -n "${SECONDS_:-}" ] && extra+=(--seconds "$SECONDS_")
for item in "$@"; do
  head=${item%%:*}; limit=560; [ "$item" != "$head" ] && limit=${item#*:}
  name=${head%%@*}; only=()
  [ "$head" != "$name" ] && only=(--only "${head#*@}")
  start=$(date +%s)
  timeout "$limit" python -m eval --experiment tune --disturbance "$name" ${only[@]+"${only[@]}"} \
    --num-robots "${NUM_ROBOTS:-256}" "${extra[@]}" --out "$dir" 2>&1 | grep -v -i warp > /tmp/log_one
  rc=${PIPESTATUS[0]}
  { echo "== $head (rc $rc, $(( $(date +%s) - start )) s)"; cat /tmp/log_one; } >> "$out/log"
  echo "== $head (rc $rc, $(( $(date +%s) - start )) s)"; tail -n 14 /tmp/log_one
  tar czf "$out/tune.tgz" "$dir"
done

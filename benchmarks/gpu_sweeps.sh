#!/usr/bin/env bash
# The experiments at >= 256 robots and the paper's durations, in one device call, each
# experiment cut at its own limit so a slow one leaves the others' results:
#
#   bash benchmarks/gpu_sweeps.sh [EXPERIMENT[@ONLY][#ROBOTS][:LIMIT_S] ...]    # on the GPU machine, after the install line
#
# EXPERIMENT#ROBOTS runs that experiment with ROBOTS robots per row instead of NUM_ROBOTS (e.g.
# gain_sweep#64: its grid has 19 x 8192 robots at 256 per point).
#
# Measured on one H200 (2026-12-21), 256 robots, compile included: heavy_load 66 s, leg_torque
# 77 s, lateral_torque 66 s, mechanism 82 s, terrains 129 s, slow_motion 197 s, payload_sweep
# 200 s (both then ran 2 chunks of 8192; eval/sweeps.py chunk_size now runs 2 x 5376), stairs_payload
# > 200 s, gain_sweep > 170 s (19 chunks). Those times include disturbance.stack's old
# row-by-row stack, which took 120 s per chunk of 5376 rows on a 2-core CPU (the whole batch
# builds in 1.7 s since 2026-12-21, benchmarks/sweep_setup.py): expect the long ones to be shorter now.
#
# EXPERIMENT@a,b,c runs only those conditions (`--only a,b,c`), into OUT_DIR/only_a_b_c/ so that
# parts of one experiment keep each other's results; `python -m eval.merge OUT_DIR/only_*/NAME --out DIR`
# joins them into one, as this script does at its end for every experiment with two parts or more
# (into OUT_DIR/merged/NAME/; parts that disagree are reported and left apart). compensators one disturbance at a time on one H200 (2026-12-24, 256 robots,
# 79 rows): 130-136 s each with its programs in the compilation cache, more than 245 s for the first.
#
# Default list: heavy_load leg_torque lateral_torque slow_motion payload_sweep mechanism
# compensators gain_sweep (the flat-ground ones), 90 s each unless NAME:LIMIT says otherwise.
# NUM_ROBOTS (default 256), SECONDS_ (default: each experiment's own) and MAX_BATCH (eval's
# --max-batch, default 8192) pass through;
# RL2AC_SETTINGS (e.g. "robust") goes to every experiment that does not grid its own settings,
# and OUT_DIR (default results_gpu) names the results folder.
# $OUT/results.tgz: the results folder (results.json, CSVs, PNGs, table.md per experiment), tarred
# after each experiment; $OUT/log: their consoles, one after the other (8 files come back at most).
set -u
out=${OUT:?set OUT to the folder whose files come back}
export PYTHONUNBUFFERED=1 TQDM_DISABLE=1
# JAX's persistent compilation cache: a rerun of an experiment (RL2AC_SETTINGS=robust, or the next
# call on the same warm machine, which keeps ignored folders) loads its programs instead of compiling
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-$PWD/.jax_cache}
list=("$@")
[ ${#list[@]} -gt 0 ] || list=(heavy_load leg_torque lateral_torque slow_motion:240 payload_sweep:240 mechanism
                              compensators:300 gain_sweep#64:300)
extra=()
[ -n "${SECONDS_:-}" ] && extra+=(--seconds "$SECONDS_")
[ -n "${MAX_BATCH:-}" ] && extra+=(--max-batch "$MAX_BATCH")
dir=${OUT_DIR:-results_gpu}
mkdir -p "$dir"
for item in "${list[@]}"; do
  head=${item%%:*}; limit=90; [ "$item" != "$head" ] && limit=${item#*:}
  robots=${NUM_ROBOTS:-256}; case $head in *'#'*) robots=${head##*#}; head=${head%%#*} ;; esac
  name=${head%%@*}; only=(); to=$dir
  if [ "$head" != "$name" ]; then only=(--only "${head#*@}"); to="$dir/only_$(echo "${head#*@}" | tr , _)"; fi
  own=()
  case $name in compensators|gain_sweep|leakage_sweep) ;;
    *) [ -n "${RL2AC_SETTINGS:-}" ] && own=(--rl2ac-settings "$RL2AC_SETTINGS") ;; esac
  start=$(date +%s)
  timeout "$limit" python -m eval --experiment "$name" --num-robots "$robots" ${extra[@]+"${extra[@]}"} \
    ${own[@]+"${own[@]}"} ${only[@]+"${only[@]}"} \
    --out "$to" 2>&1 \
    | grep -v -i warp > /tmp/log_one
  rc=${PIPESTATUS[0]}
  { echo "== $head (rc $rc, $(( $(date +%s) - start )) s)"; cat /tmp/log_one; } >> "$out/log"
  echo "== $head (rc $rc, $(( $(date +%s) - start )) s)"; tail -n 14 /tmp/log_one
  tar czf "$out/results.tgz" "$dir"
done
# parts of one experiment (EXPERIMENT@... runs) joined into OUT_DIR/merged/NAME/ (eval.merge)
for name in $(for d in "$dir"/only_*/*/; do [ -f "$d/results.json" ] && basename "$d"; done | sort -u); do
  parts=(); for d in "$dir"/only_*/"$name"; do [ -f "$d/results.json" ] && parts+=("$d"); done
  [ ${#parts[@]} -ge 2 ] || continue
  python -m eval.merge "${parts[@]}" --out "$dir/merged" 2>&1 | grep -v -i warp | tee -a "$out/log"
done
tar czf "$out/results.tgz" "$dir"

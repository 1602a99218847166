#!/usr/bin/env bash
# The paper-scale policy's checks in one device call, after its training chain ends
# (benchmarks/paper_train.sh; the final snapshot is in runs/paper/snapshots/ or checkpoints/scale/):
#
#   bash benchmarks/paper_scale_eval.sh [RUN]    # on the GPU machine, after the install line; RUN default runs/paper
#
# 1. eval.walk on RUN's newest checkpoint: the five walking criteria at the sweeps' 1 ms x 20,
#    256 robots x 10 s ($OUT/walk.json, for `python -m train.ship RUN --walk-json walk.json`);
# 2. the scale experiment on every snapshot (checkpoints/scale plus RUN/snapshots), 256 robots,
#    the paper's 10 s ($OUT/scale.tgz: results.json, table.md, scale.csv, scale.png);
# 3. studies.fall_anatomy on RUN under 19 kg and the RF-leg torque, at the sweeps' 1 kHz and at
#    legged_gym's 200 Hz ($OUT/fall_anatomy_1khz.json, $OUT/fall_anatomy_200hz.json).
# Each step is cut at its limit (WALK_S 120, SCALE_S 240, FALL_S 90 each); $OUT/log holds the consoles.
set -u
run=${1:-runs/paper}
out=${OUT:?set OUT to the folder whose files come back}
export PYTHONUNBUFFERED=1 TQDM_DISABLE=1
mkdir -p /tmp/snaps
for d in checkpoints/scale/* "$run"/snapshots/*; do [ -d "$d" ] && ln -sfn "$PWD/$d" /tmp/snaps/"$(basename "$d")"; done
{
  timeout "${WALK_S:-120}" python -m eval.walk --checkpoint "$run" --num-robots 256 --seconds 10 --out "$out/walk.json"
  timeout "${SCALE_S:-240}" python -m eval --experiment scale --checkpoints /tmp/snaps --num-robots 256 \
    --max-batch 32768 --out /tmp/scale_results
  tar czf "$out/scale.tgz" -C /tmp/scale_results scale
  for physics in sweeps legged_gym; do
    timeout "${FALL_S:-90}" python -m studies.fall_anatomy --checkpoint "$run" --num-robots 256 --seconds 10 \
      --physics "$physics" --out "$out/fall_anatomy_$([ $physics = sweeps ] && echo 1khz || echo 200hz).json"
  done
} 2>&1 | grep --line-buffered -v -i warp > "$out/log"
tail -n 40 "$out/log"

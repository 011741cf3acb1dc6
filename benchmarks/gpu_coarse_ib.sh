#!/usr/bin/env bash
# The paper's coarse scene (configs/zebrafish_coarse.toml: h = 10 um, the IB tube) for two cycles on the
# GPU machine (issue 5), in calls of at most 600 s: each call runs until LIMIT_S, stops the run with a
# checkpoint (SIGTERM) and the next call resumes it. The one change from the shipped scene: the outlet is
# updated every 10 steps so that a block of 10 steps is one CUDA graph (docs/accuracy.md: blocks of 10
# change the solid-cell scene's second-cycle metrics by less than 0.1%). From the repository root of a
# copy installed as in ../shared/tools/gpu/README.md (PYTHONPATH=/tmp/site, python3 -P):
#
#     bash benchmarks/gpu_coarse_ib.sh OUT_DIR [LIMIT_S] [SPREADING] [DT_S] [CONFIG]
#
# DT_S replaces the scene's dt (2e-6 s): at the paper's dt the second cycle went unstable at t = 0.467 s
# with the first calibrated curve (benchmarks/results/2026-12-13-h100-session7), and the default scene
# with the paper scenes' start-up and the second-cycle curve fails its second closure at its own dt
# but passes at three quarters of it (benchmarks/results/2026-12-14-session12-cpu): 1.5e-6 is the dt
# to try first (426,667 steps, ~8 minutes on an H100: two calls). CONFIG (default
# configs/zebrafish_coarse.toml) runs another scene the same way, e.g. configs/zebrafish_coarse_mask.toml,
# so that its pictures can be drawn here too; SPREADING replaces the scene's spreading line where it has
# one (the solid-cell scenes have none: they spread atomic). When the run is complete it packs
# summary.json, the time series and the snapshots that the report and the pictures read
# (benchmarks/thin_run.py) into OUT_DIR/LABEL_two_cycles.tar (LABEL: the config's name), and copies
# model.h5 beside it (a call returns at most 8 files); while it is not, OUT_DIR/timeseries_partial.h5.
set -u
OUT=${1:?usage: bash benchmarks/gpu_coarse_ib.sh OUT_DIR [LIMIT_S] [SPREADING] [DT_S] [CONFIG]}
LIMIT_S=${2:-570}
SPREADING=${3:-chunked}
DT_S=${4:-2.0e-6}
CONFIG=${5:-configs/zebrafish_coarse.toml}
LABEL=$(basename "$CONFIG" .toml)
RUN=/tmp/zfwarp_${LABEL}_$DT_S
SCENE=/tmp/zfwarp_window_scenes/${LABEL}_blocks10_$DT_S.toml
mkdir -p "$OUT" /tmp/zfwarp_window_scenes
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee -a "$OUT/card.txt"
sed -e "s/^name = \".*\"/name = \"${LABEL}_blocks10\"/" -e "s/^dt_s = .*/dt_s = $DT_S/" -e '/^update_every_steps/d' \
    -e 's/^parameters = "derived"/parameters = "derived"\nupdate_every_steps = 10/' \
    -e "s/^spreading = .*/spreading = \"$SPREADING\"/" "$CONFIG" > $SCENE
RESUME=""
ls $RUN/checkpoint_*.h5 > /dev/null 2>&1 && RESUME="--resume"
echo "$LABEL, spreading $SPREADING, dt $DT_S s, ${RESUME:-from rest}, until t=$LIMIT_S s"
timeout -s TERM $((LIMIT_S - SECONDS)) python3 -P -m zfwarp.simulate --config $SCENE --device cuda --out $RUN \
  --no-pictures --no-progress $RESUME > /tmp/zfwarp_$LABEL.log 2>&1
RC=$?
echo "simulate rc=$RC t=$SECONDS s"
tr '\r' '\n' < /tmp/zfwarp_$LABEL.log | grep -v "^\s*$" | grep -v Warn > "$OUT/simulate_log_$(date +%H%M%S).txt"
tail -n 40 /tmp/zfwarp_$LABEL.log | cut -c1-200
if [ $RC -eq 0 ] && [ -f $RUN/summary.json ]; then
  THIN=/tmp/zfwarp_${LABEL}_thin
  rm -rf $THIN && python3 -P benchmarks/thin_run.py $RUN $THIN && cp $SCENE $THIN/ && mv $THIN/model.h5 "$OUT/"
  tar -cf "$OUT/${LABEL}_two_cycles.tar" -C $THIN . && ls -la $THIN "$OUT"
else
  # the time series so far comes back too, so that a lease lost before the next call still shows how
  # far the run got and how it went (the closing transients)
  ls $RUN | tail -3 && [ -f $RUN/timeseries.h5 ] && cp $RUN/timeseries.h5 "$OUT/timeseries_partial.h5"
fi

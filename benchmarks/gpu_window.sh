#!/usr/bin/env bash
# GPU measurements in one window of at most 600 s, most valuable first (each step stops by itself
# before the next would overrun). From the repository root of a copy installed as in
# ../shared/tools/gpu/README.md (PYTHONPATH=/tmp/site, python3 -P):
#
#     bash benchmarks/gpu_window.sh OUT_DIR [OUTLET_EVERY_STEPS]
#
# 1. spreading and interpolation, 600k points (bench --only ib);
# 2. the coarse solid-cell scene's step, atomic against chunked spreading (step_profile);
# 3. the fine scene's step, chunked (as shipped) against atomic;
# 4. the coarse solid-cell scene's two cycles through simulate with the faster spreading, the outlet
#    every OUTLET_EVERY_STEPS steps (default 10, as shipped; 1 measures the outlet's lag against the
#    shipped scene's run on the same card: benchmarks/results/2026-12-13-h100-session7).
# The fine model is built in the background first (35-90 s on 16 cores).
# A call returns at most 8 files: the two-cycle run's summary and time series are copied last.
set -u
OUT=${1:?usage: bash benchmarks/gpu_window.sh OUT_DIR [OUTLET_EVERY_STEPS]}
OUTLET_EVERY=${2:-10}
SCENES=/tmp/zfwarp_window_scenes
mkdir -p "$OUT" "$SCENES"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$OUT/card.txt"

# scene variants (one line changed or added each); the fine ones read the model built below
with_spreading() { sed "/^spreading = /d; s/^delta = \"IB_5\"/delta = \"IB_5\"\nspreading = \"$1\"/"; }
named() { sed "s/^name = \".*\"/name = \"$1\"/"; }
prebuilt() { sed "s|^delta = \"IB_5\"|delta = \"IB_5\"\nmodel_file = \"$SCENES/fine/model.h5\"|"; }
for s in atomic chunked; do
  with_spreading $s < configs/zebrafish_coarse_mask.toml | named coarse_mask_$s \
    | sed "s/^update_every_steps = 10/update_every_steps = $OUTLET_EVERY/" > $SCENES/coarse_mask_$s.toml
  prebuilt < configs/zebrafish.toml | with_spreading $s | named fine_$s > $SCENES/fine_$s.toml
done
[ -f $SCENES/fine/model.h5 ] || (nice -n 10 python3 -P -m zfwarp.build_valve --config configs/zebrafish.toml \
  --out $SCENES/fine --no-pictures > $SCENES/build.log 2>&1 &)

left() { [ $SECONDS -lt $1 ]; }
timeout 60 python3 -P -m zfwarp.bench --device cuda --only ib --repeat 10 --points 600000 \
  --json "$OUT/bench_ib.json" 2>&1 | grep -E "^(spread|interp|sort)" | grep -v "_run" | cut -c1-160
echo "t=$SECONDS s"
for s in atomic chunked; do
  left 200 && timeout 60 python3 -P benchmarks/step_profile.py --config $SCENES/coarse_mask_$s.toml \
    --device cuda --steps 200 --json "$OUT/profile_coarse_mask_$s.json" 2>&1 | grep -v Warn | head -16 | cut -c1-200
  echo "t=$SECONDS s"
done
while [ ! -f $SCENES/fine/model.h5 ] && left 150; do sleep 3; done
tail -1 $SCENES/build.log
for s in chunked atomic; do
  [ -f $SCENES/fine/model.h5 ] && left 260 && timeout 50 python3 -P benchmarks/step_profile.py \
    --config $SCENES/fine_$s.toml --device cuda --steps 40 --json "$OUT/profile_fine_$s.json" 2>&1 \
    | grep -v Warn | head -24 | cut -c1-200
  echo "t=$SECONDS s"
done
BEST=$(python3 -c "
import json, sys
d = {}
for s in ('atomic', 'chunked'):
    try:
        d[s] = json.load(open('$OUT/profile_coarse_mask_' + s + '.json'))['block_step_ms']
    except (OSError, KeyError):
        pass
print(min(d, key=d.get) if d else 'atomic')")
if left 290; then
  echo "two cycles of coarse_mask_$BEST"
  timeout -s TERM $((590 - SECONDS)) python3 -P -m zfwarp.simulate --config $SCENES/coarse_mask_$BEST.toml \
    --device cuda --out $SCENES/coarse_two_cycles --no-pictures --overwrite > $SCENES/coarse.log 2>&1
  echo "simulate rc=$?"
  RUN=$SCENES/coarse_two_cycles
  tr '\r' '\n' < $SCENES/coarse.log | grep -v "^\s*$" | grep -v "step/s" > $RUN/simulate_log.txt
  tail -n 22 $RUN/simulate_log.txt | cut -c1-200
  # one file for the run (a call returns at most 8)
  tar -cf "$OUT/coarse_mask_${BEST}_k${OUTLET_EVERY}_two_cycles.tar" -C $RUN summary.json timeseries.h5 simulate_log.txt
fi
echo "t=$SECONDS s"

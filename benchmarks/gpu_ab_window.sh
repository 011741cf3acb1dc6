#!/usr/bin/env bash
# Two versions of zfwarp timed in one GPU window (issue 6), so that a change is measured against the
# code before it on the same card and the same lease. From the repository root of a snapshot
# installed as in ../shared/tools/gpu/README.md (PYTHONPATH=/tmp/site, python3 -P), with the older
# version's package beside it:
#
#     bash benchmarks/gpu_ab_window.sh OUT_DIR OLD_SITE [STAGES]
#
# OLD_SITE is a directory holding the older version's package as zfwarp/ (its kernels/ copied into
# zfwarp/kernels), put ahead of PYTHONPATH for the "old" runs. STAGES (default "profile coarse bench
# agreement"), comma or space separated, so that a window can be spent in short calls:
# 1. profile: the fine scene (configs/zebrafish.toml, chunked spreading) with each version,
#    benchmarks/step_profile.py of that version, 40 steps, outlet every step; the fine model is
#    built once (in the background, 35-90 s on 16 cores) and read by both;
# 2. coarse: the same for configs/zebrafish_coarse.toml (the IB tube, chunked spreading);
# 3. bench: `python -m zfwarp.bench --device cuda` of the newer version (every kernel row, the
#    phases, the fraction of the copy's bandwidth);
# 4. agreement: the float64 agreement scene's 200 steps (atomic and chunked spreading) of the newer
#    version, for comparison with its CPU runs (benchmarks/cpu_gpu_agreement.py compare).
# Each version compiles its own kernels the first time (tens of seconds a module on a fresh machine).
set -u
OUT=${1:?usage: bash benchmarks/gpu_ab_window.sh OUT_DIR OLD_SITE [STAGES]}
OLD_SITE=${2:?usage: bash benchmarks/gpu_ab_window.sh OUT_DIR OLD_SITE [STAGES]}
STAGES=" $(echo "${3:-profile coarse bench agreement}" | tr ',' ' ') "
stage() { case "$STAGES" in *" $1 "*) return 0;; esac; return 1; }
left() { [ $SECONDS -lt $1 ]; }
SCENES=/tmp/zfwarp_ab_scenes
mkdir -p "$OUT" "$SCENES"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$OUT/card.txt"
OLD_PATH="$(cd "$OLD_SITE" && pwd):${PYTHONPATH:-}"

if stage profile && [ ! -f $SCENES/fine/model.h5 ] && ! pgrep -f "build_valve --config configs/zebrafish.toml" > /dev/null; then
  (nice -n 10 python3 -P -m zfwarp.build_valve --config configs/zebrafish.toml --out $SCENES/fine --no-pictures \
    > $SCENES/build.log 2>&1 &)
fi
sed "s|^delta = \"IB_5\"|delta = \"IB_5\"\nmodel_file = \"$SCENES/fine/model.h5\"|; s/^name = \".*\"/name = \"fine_chunked\"/" \
  configs/zebrafish.toml > $SCENES/fine_chunked.toml

# profile SCENE LABEL: step_profile of each version (its own benchmarks/step_profile.py), 40 steps
profile() {
  for version in old new; do
    [ -f "$OUT/profile_${2}_$version.json" ] && continue
    left 520 || return
    if [ $version = old ]; then
      SCRIPT="$OLD_SITE/step_profile.py"; RUNPATH=$OLD_PATH
    else
      SCRIPT=benchmarks/step_profile.py; RUNPATH=${PYTHONPATH:-}
    fi
    PYTHONPATH=$RUNPATH timeout 150 python3 -P "$SCRIPT" --config "$1" --device cuda --steps 40 \
      --json "$OUT/profile_${2}_$version.json" 2>&1 | grep -v Warn | head -16 | cut -c1-160
    echo "$2 $version done t=$SECONDS s"
  done
}

if stage profile; then
  while [ ! -f $SCENES/fine/model.h5 ] && left 300; do sleep 3; done
  [ -f $SCENES/fine/model.h5 ] && profile $SCENES/fine_chunked.toml fine
fi
stage coarse && profile configs/zebrafish_coarse.toml coarse

if stage bench && left 360; then
  timeout $((590 - SECONDS)) python3 -P -m zfwarp.bench --device cuda --repeat 20 --json "$OUT/bench_cuda.json" \
    --overwrite 2>&1 | grep -v Warn | tee "$OUT/bench_cuda.txt" | head -60
fi

AGREE=benchmarks/results/2026-12-13-session9/agree
for s in atomic chunked; do
  CONFIG=benchmarks/scenes/agreement_small_float64.toml
  [ $s = chunked ] && CONFIG=$AGREE/agreement_small_float64_chunked.toml
  stage agreement && left 540 && timeout 60 python3 -P benchmarks/cpu_gpu_agreement.py run --config $CONFIG \
    --device cuda --steps 200 --model benchmarks/results/2026-12-13-h100-session3/agree/model.h5 \
    --out "$OUT/agree_gpu_$s.npz" 2>&1 | grep -v Warn | tail -1
  [ -f "$OUT/agree_gpu_$s.npz" ] && python3 -P benchmarks/cpu_gpu_agreement.py compare $AGREE/cpu_$s.npz \
    "$OUT/agree_gpu_$s.npz" 2>&1 | tail -6
done
echo "t=$SECONDS s"

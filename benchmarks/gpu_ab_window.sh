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
# 0. cuda_tests: the tests of the multigrid and IB kernels on CUDA alone (`pytest -k cuda`: the tests'
#    device fixture adds cuda where there is one), into OUT_DIR/cuda_tests.txt; run it before
#    anything long after a kernel change that has not yet run on a GPU;
# 1. profile: the fine scene (configs/zebrafish.toml, chunked spreading) with each version,
#    benchmarks/step_profile.py of that version (the newer one where OLD_SITE has none), 40 steps,
#    the outlet as the scene ships it; the fine model is built once (in the background, 35-90 s on
#    16 cores) and read by both;
# 2. coarse: the same for configs/zebrafish_coarse.toml (the IB tube, chunked spreading);
#    fine_k10: the newer version alone on the fine scene with the outlet every 10 steps (its step as
#    blocks of 10, one graph a block), whatever the scene file ships;
# 3. bench: `python -m zfwarp.bench --device cuda` of the newer version (every kernel row, the
#    phases, the fraction of the copy's bandwidth);
# 4. agreement: the float64 agreement scene's 200 steps (atomic and chunked spreading) of the newer
#    version, for comparison with its CPU runs (benchmarks/cpu_gpu_agreement.py compare);
# 5. coarse_mask_run: the newer version's simulate of configs/zebrafish_coarse_mask.toml, two
#    cycles, its summary and log into OUT_DIR/coarse_mask_two_cycles.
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

if stage cuda_tests; then
  timeout 200 python3 -P -m pytest -q -k cuda -p no:cacheprovider tests/test_multigrid.py tests/test_ib_sorted_spreading.py \
    tests/test_ib.py > "$OUT/cuda_tests.txt" 2>&1
  echo "cuda_tests rc=$? t=$SECONDS s" | tee -a "$OUT/cuda_tests.txt"
  grep -v Warn "$OUT/cuda_tests.txt" | tail -8 | cut -c1-200
fi

if { stage profile || stage fine_k10; } && [ ! -f $SCENES/fine/model.h5 ] && ! pgrep -f "build_valve --config configs/zebrafish.toml" > /dev/null; then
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
      # before the twelfth session the script timed the first block's capture inside block_step_ms
      # (docs/performance.md entry 24): the newer one times both versions alike where their APIs agree
      [ -f "$SCRIPT" ] || SCRIPT=benchmarks/step_profile.py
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
if stage fine_k10 && [ ! -f "$OUT/profile_fine_k10_new.json" ]; then
  while [ ! -f $SCENES/fine/model.h5 ] && left 300; do sleep 3; done
  sed '/^update_every_steps/d; s/^parameters = "derived"/parameters = "derived"\nupdate_every_steps = 10/; s/^name = "fine_chunked"/name = "fine_chunked_k10"/' \
    $SCENES/fine_chunked.toml > $SCENES/fine_chunked_k10.toml
  timeout 150 python3 -P benchmarks/step_profile.py --config $SCENES/fine_chunked_k10.toml --device cuda --steps 40 \
    --json "$OUT/profile_fine_k10_new.json" 2>&1 | grep -v Warn | head -3 | cut -c1-400
  echo "fine_k10 new done t=$SECONDS s"
fi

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

if stage coarse_mask_run && left 300; then
  RUN=/tmp/zfwarp_ab_runs/coarse_mask_two_cycles
  timeout $((590 - SECONDS)) python3 -P -m zfwarp.simulate --config configs/zebrafish_coarse_mask.toml --device cuda \
    --out $RUN --no-pictures --no-progress --overwrite > $SCENES/coarse_mask_run.log 2>&1
  echo "coarse_mask_run rc=$? t=$SECONDS s"
  mkdir -p "$OUT/coarse_mask_two_cycles"
  cp $RUN/summary.json "$OUT/coarse_mask_two_cycles/" 2>/dev/null
  grep -v Warn $SCENES/coarse_mask_run.log > "$OUT/coarse_mask_two_cycles/simulate_log.txt"
  tail -30 "$OUT/coarse_mask_two_cycles/simulate_log.txt"
fi

#!/usr/bin/env bash
# The GPU points of the accuracy chart and a re-measure of the fine step, in one call of at most
# 600 s (issues 6 and 7). From the repository root of a copy installed as in
# ../shared/tools/gpu/README.md (PYTHONPATH=/tmp/site, python3 -P), after writing the study's scenes
# here (the GPU machine has no Dask; the scenes are run one by one with simulate):
#
#     python -m zfwarp.study benchmarks/results/2026-12-13-study/closing_gpu.toml --out runs/closing_gpu --write-scenes
#     bash benchmarks/gpu_study_window.sh OUT_DIR [STAGES] [STABILITY_STUDY]
#
# STAGES (default "closing profile agreement stability"), comma or space separated, picks the parts
# below, so that a window can be spent in short calls (a machine taken back mid-call loses only
# that call); the runs live in /tmp/zfwarp_runs on the GPU machine, so a later call resumes them.
# 1. closing_gpu's three runs (h = 20, 10, 5 um), each into runs/closing_gpu/runs/<label>/simulate,
#    packed into OUT_DIR/closing_gpu_runs.tar (thinned: summary, time series, structure, scene);
# 2. the fine scene's step profile (chunked spreading as shipped; the kernel table from the running
#    state, so that its solves are those of the replays);
# 3. the float64 CPU/GPU agreement runs (atomic as the agreement scene, and chunked spreading);
# 4. with time left and a STABILITY_STUDY file, that stability study's points in this process
#    (`--serial`), packed into OUT_DIR/stability_points.tar.
# The fine model is built in the background first (35-90 s on 16 cores). The stability stage needs
# tomli_w (the study writes each trial's scene with it), which the GPU machine lacks: carry its
# package directory (python -c "import tomli_w; print(tomli_w.__file__)") and copy it into /tmp/site.
# A stability study file with `also = [...]` (stability_gpu.toml) needs those result directories in
# the snapshot; benchmarks/results/2026-12-13-h200-session8/stability_gpu_h10.toml has none.
set -u
OUT=${1:?usage: bash benchmarks/gpu_study_window.sh OUT_DIR [STAGES] [STABILITY_STUDY]}
STAGES=" $(echo "${2:-closing profile agreement stability}" | tr ',' ' ') "
STABILITY=${3:-}
RUNS=/tmp/zfwarp_runs
stage() { case "$STAGES" in *" $1 "*) return 0;; esac; return 1; }
LABELS="h20 h10 h5"
case "$STAGES" in *" closing_small "*) LABELS="h20 h10";; *" closing_h5 "*) LABELS="h5";; esac
[ -d $RUNS/closing_gpu ] || { mkdir -p $RUNS && cp -r runs/closing_gpu $RUNS/; }
SCENES=/tmp/zfwarp_window_scenes
mkdir -p "$OUT" "$SCENES"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$OUT/card.txt"
left() { [ $SECONDS -lt $1 ]; }

sed "s|^delta = \"IB_5\"|delta = \"IB_5\"\nmodel_file = \"$SCENES/fine/model.h5\"|; s/^name = \".*\"/name = \"fine_chunked\"/" \
  configs/zebrafish.toml > $SCENES/fine_chunked.toml
stage profile && [ ! -f $SCENES/fine/model.h5 ] && (nice -n 10 python3 -P -m zfwarp.build_valve --config configs/zebrafish.toml \
  --out $SCENES/fine --no-pictures > $SCENES/build.log 2>&1 &)

for label in $LABELS; do
  stage closing || stage closing_small || stage closing_h5 || break
  RUN=$RUNS/closing_gpu/runs/$label
  [ -f $RUN/simulate/summary.json ] && continue
  RESUME=""
  ls $RUN/simulate/checkpoint_*.h5 > /dev/null 2>&1 && RESUME="--resume"
  left 420 || break
  timeout -s TERM $((430 - SECONDS)) python3 -P -m zfwarp.simulate --config $RUN/scene.toml --out $RUN/simulate \
    --device cuda --no-pictures --no-progress $RESUME > $SCENES/closing_$label.log 2>&1
  echo "$label rc=$? t=$SECONDS s: $(grep -E '^[0-9]+ steps in' $SCENES/closing_$label.log | tail -1)"
done
python3 - <<EOF
import json, pathlib
for label in ("h20", "h10", "h5"):
    f = pathlib.Path(f"$RUNS/closing_gpu/runs/{label}/simulate/summary.json")
    if f.is_file():
        s = json.loads(f.read_text())
        print(label, {k: s.get(k) for k in ("steps", "wall_time_s", "ms_per_step", "cg_iterations_mean", "device")})
EOF
tar -cf "$OUT/closing_gpu_runs.tar" --exclude='fields*.h5' --exclude='checkpoint_*' --exclude='model.h5' --exclude='structure.h5' \
  --exclude='last_good_state.h5' --exclude='vtk' -C $RUNS closing_gpu/runs
ls -la "$OUT/closing_gpu_runs.tar"

while stage profile && [ ! -f $SCENES/fine/model.h5 ] && left 500; do sleep 3; done
stage profile && [ -f $SCENES/fine/model.h5 ] && left 500 && timeout 70 python3 -P benchmarks/step_profile.py \
  --config $SCENES/fine_chunked.toml --device cuda --steps 40 --json "$OUT/profile_fine_chunked.json" 2>&1 \
  | grep -v Warn | head -24 | cut -c1-200
echo "t=$SECONDS s"

AGREE=benchmarks/results/2026-12-13-h100-session3/agree
sed 's/^scheme = "midpoint"/scheme = "midpoint"\nspreading = "chunked"/; s/^name = ".*"/name = "agreement_small_float64_chunked"/' \
  benchmarks/scenes/agreement_small_float64.toml > $SCENES/agreement_chunked.toml
for s in atomic chunked; do
  CONFIG=benchmarks/scenes/agreement_small_float64.toml
  [ $s = chunked ] && CONFIG=$SCENES/agreement_chunked.toml
  stage agreement && left 540 && timeout 40 python3 -P benchmarks/cpu_gpu_agreement.py run --config $CONFIG --device cuda --steps 200 \
    --model $AGREE/model.h5 --out "$OUT/agree_gpu_$s.npz" 2>&1 | grep -v Warn | tail -2
done
echo "t=$SECONDS s"

if stage stability && [ -n "$STABILITY" ] && ! python3 -c "import tomli_w" 2> /dev/null; then
  echo "stability stage skipped: tomli_w is not importable (see the header)"
elif stage stability && [ -n "$STABILITY" ] && left 450; then
  timeout -s TERM $((590 - SECONDS)) python3 -P -m zfwarp.study "$STABILITY" --serial --out $RUNS/stability_gpu 2>&1 \
    | grep -v Warn | tail -8
  tar -cf "$OUT/stability_points.tar" --exclude='fields*.h5' --exclude='checkpoint_*' -C $RUNS stability_gpu
fi
echo "t=$SECONDS s"

#!/usr/bin/env bash
# session 8: the fine step before (commit 60c8c2e, /tmp/site_old) and after (HEAD, /tmp/site) the paired interpolation, same call
set -u
OUT=$1
S=/tmp/zfwarp_window_scenes
mkdir -p $S /tmp/site_old
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee $OUT/card.txt
for f in /tmp/site/*; do [ "$(basename $f)" = zfwarp ] || ln -sfn $f /tmp/site_old/; done
rm -rf /tmp/site_old/zfwarp && cp -r old/zfwarp /tmp/site_old/zfwarp && cp -r old/kernels /tmp/site_old/zfwarp/kernels
sed "s|^delta = \"IB_5\"|delta = \"IB_5\"\nmodel_file = \"$S/fine/model.h5\"|; s/^name = \".*\"/name = \"fine_chunked_k10\"/; s/^parameters = \"derived\"/parameters = \"derived\"\nupdate_every_steps = 10/" configs/zebrafish.toml > $S/fine_k10.toml
grep -n "update_every\|model_file\|spreading" $S/fine_k10.toml
[ -f $S/fine/model.h5 ] || (nice -n 10 python3 -P -m zfwarp.build_valve --config configs/zebrafish.toml --out $S/fine --no-pictures > $S/build.log 2>&1 &)
echo "bench skipped"
echo "t=$SECONDS"
while [ ! -f $S/fine/model.h5 ] && [ $SECONDS -lt 200 ]; do sleep 3; done
for round in 1; do
  for which in new old; do
    P=/tmp/site; [ $which = old ] && P=/tmp/site_old
    PYTHONPATH=$P timeout 100 python3 -P benchmarks/step_profile.py --config $S/fine_k10.toml --device cuda --steps 40 \
      --json $OUT/profile_fine_k10_${which}_$round.json 2>&1 | grep -v Warn | head -5 | cut -c1-700
    echo "$which round $round t=$SECONDS"
  done
  [ $SECONDS -gt 330 ] && break
done

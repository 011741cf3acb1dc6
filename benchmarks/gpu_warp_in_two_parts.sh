#!/usr/bin/env bash
# Warp for the offline GPU machine in two calls instead of three. ../shared/tools/gpu/prepare-warp.sh
# splits the 149 MB warp-lang wheel into three parts; repacked as a tar.xz of the wheel's files without
# its examples and tests (98 MB), it travels in two halves of 47 MiB, each beside a working tree of
# up to ~16 MiB under the 64 MiB a call carries: move benchmarks/results/2026-12-13-h100-session4
# (17 MB) aside for those two calls (`mv -T`, and back before any commit). One call fewer is one
# take-back fewer to lose a lease to. From the repository root, after prepare-warp.sh (xz: ~4 minutes
# on 2 cores):
#
#     bash benchmarks/gpu_warp_in_two_parts.sh          # writes .gpu/xa and .gpu/xb (git-ignored)
#
# Then, on the GPU machine, in the repository root:
#     call 1, carry [".gpu/xa"]:  mkdir -p /tmp/xparts && cp .gpu/xa/xpart00 /tmp/xparts/
#     call 2, carry [".gpu/xb"]:  bash .gpu/xb/install.sh && export PYTHONPATH=/tmp/site && python3 -P -m zfwarp.bench ...
# install.sh joins the parts, checks the hash, unpacks warp into /tmp/site (with Python's tarfile, so
# no xz binary is needed there) and copies zfwarp/ and kernels/ (as zfwarp.kernels) beside it. Checked
# here (the unpacked warp imports and runs); on the GPU machine not yet: the twelfth session's two
# calls with it were taken back before they returned.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
for part in .gpu/wp1/part00 .gpu/wp2/part01 .gpu/wp3/part02 .gpu/wp3/SHA256; do
  [ -f $part ] || { echo "gpu_warp_in_two_parts: no $part; run bash ../shared/tools/gpu/prepare-warp.sh first" >&2; exit 2; }
done
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cat .gpu/wp1/part00 .gpu/wp2/part01 .gpu/wp3/part02 > "$work/warp.whl"
echo "$(cat .gpu/wp3/SHA256)  $work/warp.whl" | sha256sum -c - > /dev/null
mkdir "$work/files" && (cd "$work/files" && python3 -m zipfile -e ../warp.whl . && rm -rf warp/examples warp/tests)
tar -cf - -C "$work/files" . | xz -T0 -9e > "$work/warp.tar.xz"
rm -rf .gpu/xa .gpu/xb && mkdir -p .gpu/xa .gpu/xb
split -n 2 -d "$work/warp.tar.xz" "$work/xpart"
mv "$work/xpart00" .gpu/xa/ && mv "$work/xpart01" .gpu/xb/
sha256sum "$work/warp.tar.xz" | cut -d' ' -f1 > .gpu/xb/SHA256
cat > .gpu/xb/install.sh <<'EOF'
#!/usr/bin/env bash
# On the GPU machine, in the second call (benchmarks/gpu_warp_in_two_parts.sh wrote this).
set -euo pipefail
cat /tmp/xparts/xpart00 .gpu/xb/xpart01 > /tmp/warp.tar.xz
echo "$(cat .gpu/xb/SHA256)  /tmp/warp.tar.xz" | sha256sum -c -
mkdir -p /tmp/site && python3 -c "import tarfile; tarfile.open('/tmp/warp.tar.xz').extractall('/tmp/site')"
rm -rf /tmp/site/zfwarp && cp -r zfwarp /tmp/site/zfwarp && rm -rf /tmp/site/zfwarp/kernels && cp -r kernels /tmp/site/zfwarp/kernels
PYTHONPATH=/tmp/site python3 -P -c "import warp, zfwarp; print('warp', warp.__version__, 'zfwarp from', zfwarp.__file__)"
EOF
du -sh .gpu/xa .gpu/xb

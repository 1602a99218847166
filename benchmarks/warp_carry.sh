#!/usr/bin/env bash
# warp-lang for the GPU machine, in parts small enough to travel beside the working tree.
#
# mujoco-mjx vendors MuJoCo Warp (mujoco.mjx.third_party.mujoco_warp); `impl="warp"` needs only
# the warp-lang package, whose wheel (1.18.0: 142 MiB) is larger than a device call carries. Here:
#
#   bash benchmarks/warp_carry.sh pack [PART_MIB]      # -> .warp_parts/p0, p1, ... (git-ignored)
#
# downloads warp-lang (WARP_VERSION, default 1.18.0: the version the GPU wheels' mujoco-mjx 3.17.0
# pins; mujoco-mjx 4.2.0 pins 1.20.0), the Python 3.12 x86-64 wheel, unpacks it, and splits its
# xz-compressed tar (1.18.0: 96 MiB) into parts of PART_MIB (default 21: a 41 MiB tree
# plus one part stays under the 64 MiB a call carries). Carry one part per call, `.warp_parts/p0`
# then `.warp_parts/p1` ..., back to back (a warm machine keeps the ignored parts already there).
# Then, in the call that runs the benchmark (on the GPU machine, after the install line):
#
#   bash benchmarks/warp_carry.sh unpack [SITE]      # SITE default /tmp/site
#
# checks the parts against .warp_parts/SHA256 (written by pack, carried with the first part) and
# extracts warp into SITE; then `python -m benchmarks.warp_step`.
set -euo pipefail
mode=${1:?usage: warp_carry.sh pack [PART_MIB] | unpack [SITE]}
dir=.warp_parts
case $mode in
  pack)
    mib=${2:-21}
    grep -qx "/$dir/" .git/info/exclude 2>/dev/null || echo "/$dir/" >> .git/info/exclude
    tmp=$(mktemp -d)
    python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
      --platform manylinux_2_28_x86_64 -d "$tmp" "warp-lang==${WARP_VERSION:-1.18.0}"
    mkdir -p "$tmp/x" && (cd "$tmp/x" && python3 -m zipfile -e "$tmp"/warp_lang-*.whl .)
    rm -rf "$dir" && mkdir -p "$dir"
    tar cf - -C "$tmp/x" . | xz -T0 -9 | split -b "${mib}M" -d -a 1 - "$dir/p"
    (cd "$dir" && sha256sum p* > SHA256)
    rm -rf "$tmp"
    ls -l "$dir"
    ;;
  unpack)
    site=${2:-/tmp/site}
    [ -f "$dir/SHA256" ] || { echo "error: $dir/SHA256 missing: carry .warp_parts/p0 and SHA256 first" >&2; exit 2; }
    (cd "$dir" && sha256sum -c --quiet SHA256) || { echo "error: a part of $dir is missing or corrupt: carry it again" >&2; exit 2; }
    mkdir -p "$site"
    cat "$dir"/p? | xz -d | tar xf - -C "$site"
    python3 -c "import sys; sys.path.insert(0, '$site'); import warp; print('warp', warp.__version__)"
    ;;
  *) echo "error: mode $mode: use pack or unpack" >&2; exit 2 ;;
esac

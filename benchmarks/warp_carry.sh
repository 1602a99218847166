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
# xz-compressed tar (1.18.0: 96 MiB) into parts of PART_MIB (default 33: a 30 MiB tree plus one
# part stays under the 64 MiB a call carries). On the GPU machine, one call per part, back to back
# so the machine stays warm: the first carries `.whl` (the install line's wheels stay there for the
# calls after it) and runs nothing else; then each call carries `.warp_parts/pN` and
# `.warp_parts/SHA256` (not `.whl`) and runs
#
#   bash benchmarks/warp_carry.sh stash      # copies .warp_parts/* to $WARP_STASH (/tmp/warp_parts)
#
# because a carried `.warp_parts/pN` replaces the folder there and the part before it is gone. In
# the call of the last part, after the install line:
#
#   bash benchmarks/warp_carry.sh unpack [SITE]      # SITE default /tmp/site
#
# stashes that part too, checks the stashed parts against SHA256 (written by pack) and extracts
# warp into SITE; then `python -m benchmarks.warp_step`.
set -euo pipefail
mode=${1:?usage: warp_carry.sh pack [PART_MIB] | stash | unpack [SITE]}
dir=.warp_parts
stash=${WARP_STASH:-/tmp/warp_parts}
case $mode in
  pack)
    mib=${2:-33}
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
  stash)
    mkdir -p "$stash" && cp "$dir"/* "$stash"/ && ls "$stash"
    ;;
  unpack)
    site=${2:-/tmp/site}
    mkdir -p "$stash" && { [ ! -d "$dir" ] || cp "$dir"/* "$stash"/ 2>/dev/null || true; }
    [ -f "$stash/SHA256" ] || { echo "error: $stash/SHA256 missing: carry .warp_parts/SHA256 with a part and stash it" >&2; exit 2; }
    (cd "$stash" && sha256sum -c --quiet SHA256) || { echo "error: a part in $stash is missing or corrupt: carry it again and stash it" >&2; exit 2; }
    mkdir -p "$site"
    cat "$stash"/p? | xz -d | tar xf - -C "$site"
    python3 -c "import sys; sys.path.insert(0, '$site'); import warp; print('warp', warp.__version__)"
    ;;
  *) echo "error: mode $mode: use pack, stash or unpack" >&2; exit 2 ;;
esac

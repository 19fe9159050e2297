#!/usr/bin/env bash
# drjit's CPU JIT (mitsuba's llvm_* variants) needs libLLVM newer than 15.
# Install Debian's libllvm19 when we can; otherwise explain and let ledsim fall back to scalar_rgb.
set -u
for lib in /usr/lib/x86_64-linux-gnu/libLLVM-19.so* /usr/lib/*/libLLVM.so.1[6-9]* /usr/lib/*/libLLVM-1[6-9]*.so*; do
  [ -e "$lib" ] && exit 0
done
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "ledsim setup: installing libllvm19 (drjit's CPU backend needs libLLVM > 15)"
  export DEBIAN_FRONTEND=noninteractive
  (apt-get install -y -qq libllvm19 >/dev/null 2>&1 || { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq libllvm19 >/dev/null 2>&1; }) \
    && exit 0
fi
echo "ledsim setup: no libLLVM > 15 found and could not install one (need root + apt: 'apt-get install libllvm19')." >&2
echo "ledsim setup: rendering will fall back to the slower scalar_rgb variant; set DRJIT_LIBLLVM_PATH to a libLLVM >= 16 to use llvm_ad_rgb." >&2
exit 0

#!/bin/bash
# A gaitctl whose compiled-in policy_nN is a candidate checkpoint or header, the rest of weights/ as
# committed, built beside a build folder without touching it or weights/: to try a training run's
# snapshot in gaitctl (the tracking profile, pushes) before deciding to deploy it with `make weights`.
#   scripts/gaitctl_with_policy.sh N CKPT_OR_HEADER OUTDIR   ->  OUTDIR/gaitctl, OUTDIR/log_features
# A header with encoder_nN.h (and decoder_nN.h) beside it outside weights/ was trained on that encoder
# (weights/scratch/): they are compiled in with it, since the planner refuses a policy on another encoder.
# It reuses the build folder's objects (run `make` first) and the Makefile's own compile and link
# commands (make -n), with weights.o compiled against OUTDIR/weights instead of weights/.
# The build folder is $GAIT_BUILD (default build/), and make is run with $GAIT_MAKEVARS (default
# BUILD=<that folder>): e.g. GAIT_BUILD=build-san GAIT_MAKEVARS="BUILD=build SAN=1" for the
# sanitizer build, as `make test-py` passes them.
set -euo pipefail
[ $# -eq 3 ] || { echo "usage: $0 N CKPT_OR_HEADER OUTDIR" >&2; exit 2; }
n=$1 cand=$2 out=$3
case $n in 2|4|8) ;; *) echo "$0: N must be 2, 4 or 8" >&2; exit 2 ;; esac
[ -f "$cand" ] || { echo "$0: $cand not found" >&2; exit 2; }
top=$(cd "$(dirname "$0")/.." && pwd)
cand=$(realpath "$cand")
mkdir -p "$out"
out=$(realpath "$out")
bdir=$(realpath -m "${GAIT_BUILD:-$top/build}")
cd "$top"
b=$(realpath -m --relative-to="$top" "$bdir")
read -r -a makevars <<< "${GAIT_MAKEVARS:-BUILD=$b}"
[ -f "$b/libgait.a" ] || { echo "$0: $b/libgait.a missing: run make first" >&2; exit 2; }
rm -rf "$out/weights" "$out/export" "$out/obj"
mkdir -p "$out/weights" "$out/obj"
cp weights/*.h "$out/weights/"
if [[ $cand == *.h ]]; then
  grep -q "policy_n$n" "$cand" || { echo "$0: $cand is not a policy_n$n header" >&2; exit 2; }
  cp "$cand" "$out/weights/policy_n$n.h"
  cdir=$(dirname "$cand")
  if [ "$cdir" != "$top/weights" ]; then
    for net in encoder decoder; do
      [ ! -f "$cdir/${net}_n$n.h" ] || cp "$cdir/${net}_n$n.h" "$out/weights/${net}_n$n.h"
    done
  fi
else
  .venv/bin/python -m train export --out "$out/export" --quiet "$cand"
  [ -f "$out/export/policy_n$n.h" ] || { echo "$0: $cand did not export a policy_n$n" >&2; exit 2; }
  cp "$out/export/policy_n$n.h" "$out/weights/policy_n$n.h"
fi
# the Makefile's commands for weights.o and gaitctl, pointed at the candidate's files
mk() { make -s -n "${makevars[@]}" -W libgait/src/weights.c "$@"; }
cc_cmd=$(mk "$b/obj/libgait/src/weights.o" | grep -- '-c libgait/src/weights.c') ||
  { echo "$0: make ${makevars[*]} does not build $b/obj/libgait/src/weights.o (GAIT_BUILD and GAIT_MAKEVARS disagree?)" >&2; exit 2; }
cc_cmd=${cc_cmd//-Iweights/-I$out/weights}
cc_cmd=${cc_cmd//"-o $b/obj/libgait/src/weights.o"/-o $out/obj/weights.o}
cc_cmd=${cc_cmd//-MMD -MP/}
eval "$cc_cmd"
cp "$b/libgait.a" "$out/libgait.a"
ar r "$out/libgait.a" "$out/obj/weights.o"  # replaces the member weights.o
ld_cmd=$(mk "$b/gaitctl" | grep -E -- "-o $b/gaitctl ")
ld_cmd=${ld_cmd//"-o $b/gaitctl"/-o $out/gaitctl}
ld_cmd=${ld_cmd//"$b/libgait.a"/$out/libgait.a}
eval "$ld_cmd"
# and log_features beside it, which `python -m train evaluate --gaitctl OUTDIR/gaitctl` needs
lf_cmd=$(mk "$b/log_features" | grep -E -- "-o $b/log_features ")
lf_cmd=${lf_cmd//"-o $b/log_features"/-o $out/log_features}
lf_cmd=${lf_cmd//"$b/libgait.a"/$out/libgait.a}
eval "$lf_cmd"
"$out/gaitctl" info | grep "policy_n$n"

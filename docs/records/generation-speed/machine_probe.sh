#!/bin/bash
# What this machine's 2 vCPUs give two copies of a loop against one (stop 37): a multiply chain
# (latency-bound; unaffected by a shared core) and a 200 KB memcpy loop (load/store-bound; slowed
# when the vCPUs share a physical core or its caches). Beside `vfaug bench pool`'s ceiling, this
# tells the machine's part in pool(2) from vfaug's. Usage: docs/records/generation-speed/machine_probe.sh
set -euo pipefail
d=$(mktemp -d); trap 'rm -rf "$d"' EXIT
here=$(dirname "$0")
gcc -O2 "$here/alu.c" -o "$d/alu"; gcc -O2 "$here/mem.c" -o "$d/mem"
t(){ local s=$(date +%s.%N); "$@" >/dev/null; local e=$(date +%s.%N); python3 -c "print($e-$s)"; }
t2(){ local s=$(date +%s.%N); "$@" >/dev/null & "$@" >/dev/null; wait; local e=$(date +%s.%N); python3 -c "print($e-$s)"; }
a1=$(t "$d/alu" 1500000000); a2=$(t2 "$d/alu" 1500000000)
m1=$(t "$d/mem" 400000 200000); m2=$(t2 "$d/mem" 400000 200000)
python3 -c "print(f'two at once / one: multiply chain {2*$a1/$a2:.3f}, 200 KB memcpy {2*$m1/$m2:.3f}')"

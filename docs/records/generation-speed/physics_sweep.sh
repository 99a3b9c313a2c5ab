#!/bin/bash
# The cost of the physics: grasp quality, demonstration and rollout success and the
# environment's speed against substeps x solver iterations x contact stiffness.
#   docs/records/generation-speed/physics_sweep.sh OUT.jsonl [VFAUG]
# One JSON line per setting, appended as each finishes (a run can be resumed: settings already
# in OUT are skipped). Needs a release build; takes about 15 min on 2 cores.
set -euo pipefail
out=$1
vfaug=${2:-target/release/vfaug}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
touch "$out"
for sub in 12 8 6 4; do
  for it in 4 2 1; do
    for hz in 240 physics; do
      [[ $hz == physics ]] && hz=$((20 * sub))
      name="substeps=$sub iterations=$it contact_hz=$hz"
      grep -qF "\"$name\"" "$out" && continue
      cfg=$tmp/c.toml
      "$vfaug" default-config | python3 -c "
import sys, re
t = sys.stdin.read()
t = re.sub(r'(?m)^substeps = .*', 'substeps = $sub', t, count=1)
t = re.sub(r'(?m)^solver_iterations = .*', 'solver_iterations = $it', t, count=1)
t = re.sub(r'(?m)^contact_hz = .*', 'contact_hz = $hz.0', t, count=1)
print(t, end='')" > "$cfg"
      sim=$("$vfaug" sim --config "$cfg" --episodes 500 --seed 11 --json --quiet | tail -n 1)
      bench=$("$vfaug" bench sim --config "$cfg" --episodes 30 --repeats 3 --json --quiet | tail -n 1)
      rm -rf "$tmp/g"
      # A setting whose demonstrations fail too often makes generate stop: recorded as such.
      gen=$("$vfaug" generate --config "$cfg" --in-process --out "$tmp/g" --json --quiet 2>"$tmp/err" | tail -n 1) \
        || gen=$(python3 -c 'import json,sys; print(json.dumps({"error": sys.argv[1]}))' "$(tail -n 1 "$tmp/err")")
      python3 - "$name" "$sub" "$it" "$hz" "$sim" "$bench" "$gen" >> "$out" <<'PY'
import json, sys
name, sub, it, hz, sim, bench, gen = sys.argv[1:]
sim, bench, gen = json.loads(sim), json.loads(bench), json.loads(gen)
row = {
    "setting": name, "substeps": int(sub), "solver_iterations": int(it), "contact_hz": float(hz),
    "scripted_success": sim["success_rate"], "max_slip_mm": sim["max_slip_mm"],
    "max_penetration_mm": sim["max_penetration_mm"],
    "env_control_steps_per_s": bench["env_control_steps_per_s"],
}
if "error" in gen:
    row["generate_error"] = gen["error"]
else:
    r = gen["rollouts"]
    row.update({
        "demo_success": gen["demos_kept"] / max(gen["demos_planned"], 1),
        "rollout_success": r["rollouts_kept"] / max(r["rollouts_attempted"], 1),
        "generate_seconds": gen["seconds"], "transitions": gen["transitions"],
    })
print(json.dumps(row))
PY
      tail -n 1 "$out"
    done
  done
done

#!/bin/bash
# Offline checks of the deploy/ files, run by .ci/run:
# - Kubernetes manifests: `kubernetes-validate --strict` (pip package; bundles the API's JSON
#   schemas, so no cluster is needed — `kubectl apply --dry-run=client` needs an API server for
#   its OpenAPI document). Strict mode rejects unknown fields, e.g. a misspelt completionMode.
# - systemd unit: `systemd-analyze verify` with ExecStart pointed at the built binary (it checks
#   that the executable exists); any warning fails, since verify itself exits 0 on unknown keys.
# - Shell scripts: `bash -n`.
#   deploy/check.sh VFAUG_BINARY [VENV_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
vfaug=$(realpath "${1:?usage: $0 VFAUG_BINARY [VENV_DIR]}")
venv=${2:-$here/../target/k8s-venv}
k8s_version=${VFAUG_K8S_VERSION:-1.31.0}

for f in "$here"/slurm/*.sh "$here"/slurm/*.sbatch; do bash -n "$f"; done
echo "shell: bash -n ok ($(ls "$here"/slurm | wc -l) scripts)"

if [[ ! -x $venv/bin/kubernetes-validate ]]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q kubernetes-validate
fi
"$venv/bin/kubernetes-validate" --strict --quiet -k "$k8s_version" "$here"/k8s/*.yaml
echo "kubernetes: $(ls "$here"/k8s/*.yaml | wc -l) manifests valid against the $k8s_version schemas (kubernetes-validate --strict)"

if ! command -v systemd-analyze >/dev/null; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends systemd >/dev/null
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
sed "s#/usr/local/bin/vfaug#$vfaug#" "$here/systemd/vfaug-serve.service" > "$tmp/vfaug-serve.service"
out=$(systemd-analyze verify "$tmp/vfaug-serve.service" 2>&1) || { echo "$out"; exit 1; }
if [[ -n $out ]]; then echo "$out"; echo "systemd-analyze verify printed warnings"; exit 1; fi
echo "systemd: vfaug-serve.service verified (systemd-analyze verify, systemd $(systemd-analyze --version | head -n 1 | awk '{print $2}'))"

#!/bin/bash
# The Slurm path, for real: a single-node Slurm cluster on localhost (Debian's slurm-wlm and munge,
# plain daemons, no systemd or cgroups), the deploy/ array + merge submitted with submit.sh, and
# the merged dataset's sha256 compared with a direct `vfaug generate` of the same configuration.
#
#   deploy/slurm/ci-test.sh [VFAUG_BINARY]      (default: target/release/vfaug; needs root)
#
# Everything the cluster writes (config, state, spool, logs, munge socket) lives in a scratch
# directory, on its own ports and munge socket, so it does not touch a Slurm or munge already on
# the machine. Daemons are stopped on exit; their logs are printed if anything fails.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
vfaug=$(realpath "${1:-target/release/vfaug}")
[[ -x $vfaug ]] || { echo "no vfaug binary at $vfaug (build it first)" >&2; exit 1; }
[[ $(id -u) == 0 ]] || { echo "needs root (apt, munged, slurmd)" >&2; exit 1; }
shards=${VFAUG_SLURM_SHARDS:-3}
timeout_s=${VFAUG_SLURM_TIMEOUT:-900}
t_start=$SECONDS

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v sbatch >/dev/null \
   || ! command -v munged >/dev/null; then
  echo "installing slurm-wlm (slurmctld slurmd slurm-client) and munge"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
fi

scratch=$(mktemp -d /tmp/vfaug-slurm.XXXXXX)
chmod 755 "$scratch"
munge_pid=""
export SLURM_CONF=$scratch/slurm.conf
ok=0
cleanup() {
  set +e
  if [[ $ok != 1 ]]; then
    echo "--- the Slurm test failed; logs follow"
    for f in "$scratch"/log/* "$scratch"/munge/*.log "$scratch"/run/*.out; do
      [[ -f $f ]] && { echo "=== $f"; tail -n 40 "$f"; }
    done
    [[ -f $scratch/slurmctld.pid ]] && timeout 10 scontrol show job 2>/dev/null | head -n 60
  fi
  pids=$(cat "$scratch"/slurmctld.pid "$scratch"/slurmd.pid 2>/dev/null)
  [[ -n $pids ]] && timeout 20 scontrol shutdown >/dev/null 2>&1
  for p in $pids; do
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill "$p" 2>/dev/null
  done
  [[ -n $munge_pid ]] && kill "$munge_pid" 2>/dev/null
  if [[ $ok == 1 ]]; then rm -rf "$scratch"; else echo "(kept $scratch)"; fi
}
trap cleanup EXIT

# munge: its own socket and pid file in the scratch directory, the packaged key.
mkdir -p "$scratch/munge" "$scratch/log" "$scratch/state" "$scratch/spool" "$scratch/run"
chown munge:munge "$scratch/munge"
chmod 755 "$scratch/munge"  # munged requires its socket directory to be searchable by all
if [[ ! -s /etc/munge/munge.key ]]; then
  (umask 077; dd if=/dev/urandom of=/etc/munge/munge.key bs=128 count=1 status=none)
  chown munge:munge /etc/munge/munge.key
fi
runuser -u munge -- munged --socket="$scratch/munge/munge.sock" \
  --pid-file="$scratch/munge/munged.pid" --log-file="$scratch/munge/munged.log" \
  --seed-file="$scratch/munge/munged.seed"
for _ in $(seq 50); do [[ -s $scratch/munge/munged.pid ]] && break; sleep 0.1; done
munge_pid=$(cat "$scratch/munge/munged.pid")
munge --socket="$scratch/munge/munge.sock" -n | unmunge --socket="$scratch/munge/munge.sock" >/dev/null

node=$(slurmd -C | head -n 1 | sed -E 's/^NodeName=[^ ]+/NodeName=localhost/; s/ UpTime=.*//')
cat > "$SLURM_CONF" <<CONF
ClusterName=vfaugci
SlurmctldHost=localhost
SlurmctldPort=${VFAUG_SLURMCTLD_PORT:-16817}
SlurmdPort=${VFAUG_SLURMD_PORT:-16818}
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$scratch/munge/munge.sock
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
MailProg=/bin/true
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerParameters=batch_sched_delay=0
ReturnToService=2
StateSaveLocation=$scratch/state
SlurmdSpoolDir=$scratch/spool
SlurmctldPidFile=$scratch/slurmctld.pid
SlurmdPidFile=$scratch/slurmd.pid
SlurmctldLogFile=$scratch/log/slurmctld.log
SlurmdLogFile=$scratch/log/slurmd.log
$node State=UNKNOWN
PartitionName=ci Nodes=localhost Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
CONF
slurmctld -i
slurmd -N localhost
for _ in $(seq 300); do
  state=$(sinfo -h -o %T 2>/dev/null | head -n 1 || true)
  [[ $state == idle ]] && break
  sleep 0.2
done
[[ $state == idle ]] || { echo "the node did not become idle (state: '${state:-none}')"; exit 1; }
echo "single-node cluster up after $((SECONDS - t_start)) s: $(sinfo -h -o '%P %D %T %c')"

# A small configuration: 3 shards of 4 demos + 10 rollouts, one worker each.
cat > "$scratch/run/job.toml" <<TOML
[dataset]
demos = 4
rollouts = 10
rnd_demos = 4
TOML
export VFAUG=$vfaug VFAUG_CONFIG=$scratch/run/job.toml VFAUG_SEED=21
read -r array merge < <("$here/submit.sh" "$shards" "$scratch/run" --cpus-per-task=1)
echo "submitted array job $array ($shards tasks) and merge job $merge (afterok:$array)"
state=""
deadline=$((SECONDS + timeout_s))
while (( SECONDS < deadline )); do
  state=$(scontrol show job "$merge" 2>/dev/null | grep -oE 'JobState=[A-Z_]+' | cut -d= -f2 || true)
  case $state in
    COMPLETED) break ;;
    FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_MEMORY|BOOT_FAIL|DEADLINE) break ;;
  esac
  sleep 1
done
[[ $state == COMPLETED ]] || { echo "merge job $merge ended in state '${state:-unknown}'"; exit 1; }
for i in $(seq 0 $((shards - 1))); do
  grep -q "from Slurm job array" "$scratch/run/vfaug-shard-${array}_$i.out" \
    || { echo "shard task $i did not log the Slurm array as its shard source"; exit 1; }
done

merged=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["sha256"])' "$scratch/run/merged/summary.json")
direct_json=$("$vfaug" generate --config "$VFAUG_CONFIG" --seed "$VFAUG_SEED" --out "$scratch/direct" \
  --workers 1 --quiet --json | tail -n 1)
direct=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["sha256"])' "$direct_json")
[[ ${#merged} == 64 && ${#direct} == 64 ]] || { echo "missing sha256 (merged '$merged', direct '$direct')"; exit 1; }
cmp "$scratch/run/merged/dataset.mcap" "$scratch/direct/dataset.mcap"
[[ $merged == "$direct" ]] || { echo "merged $merged != direct $direct"; exit 1; }
ok=1
echo "slurm: $shards-task array + afterok merge == direct generate (sha256 $merged) in $((SECONDS - t_start)) s"

#!/bin/bash
# One tessera job on a Slurm allocation: the coordinator on the first node, a worker on every
# node (the first too: the coordinator needs little CPU), all as steps of this job.
#
#   sbatch --nodes=4 deploy/slurm/tessera.sbatch SCENE.toml OUT.exr [coordinator flags...]
#
# SCENE.toml and OUT.exr must be on a file system the first node sees (the workers fetch the
# scene from the coordinator). The journal goes beside OUT.exr, so a job cancelled or timed out
# (Slurm sends SIGTERM: the current image is written) resumes when the same command is
# submitted again. TESSERA_TOKEN (exported, or generated here) guards the coordinator; set
# TESSERA_PORT to move it off 7878. `tessera` must be on the nodes' PATH (or set TESSERA).
#SBATCH --job-name=tessera
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --signal=TERM@60
#SBATCH --output=tessera-%j.log
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: sbatch deploy/slurm/tessera.sbatch SCENE.toml OUT.exr [coordinator flags...]" >&2
    exit 2
fi
scene=$1 out=$2
shift 2
tessera=${TESSERA:-tessera}
port=${TESSERA_PORT:-7878}
head=$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)
export TESSERA_TOKEN=${TESSERA_TOKEN:-$(head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n')}

# The coordinator: one task on the first node, sharing it with that node's worker.
srun --nodes=1 --ntasks=1 --nodelist="$head" --overlap --cpus-per-task=1 \
    "$tessera" coordinator "$scene" --listen "0.0.0.0:$port" -o "$out" "$@" &
coordinator=$!

# Workers: one per node, every core of it; each named after its node. They retry until the
# coordinator listens, and leave when the job is done.
srun --nodes="$SLURM_JOB_NUM_NODES" --ntasks-per-node=1 --overlap \
    bash -c 'exec "$0" worker --coordinator "http://$1:$2" --name "$(hostname)-$SLURM_PROCID"' \
    "$tessera" "$head" "$port" &
workers=$!

# Slurm's SIGTERM (scancel, the time limit) goes to the steps; pass it on and wait for both.
trap 'kill -TERM $coordinator $workers 2>/dev/null' TERM INT
status=0
wait $coordinator || status=$?
# The job is done (or stopped): the workers leave by themselves; give them a moment.
for _ in $(seq 30); do kill -0 $workers 2>/dev/null || break; sleep 1; done
kill -TERM $workers 2>/dev/null || true
wait $workers 2>/dev/null || true
exit $status

#!/usr/bin/env bash
# One shard of a grid; scripts/slurm/submit submits it as a job array (docs/CLUSTER.md).
#
#   sbatch --array=1-N shard.sbatch N OUT run|sweep [OPTIONS...]
#
# runs `experiments COMMAND OPTIONS --shard I/N --out OUT` with I the array index and, unless
# OPTIONS set --threads, one worker thread per CPU of the job. EXPERIMENTS_BIN names the binary.
#SBATCH --job-name=funnels-shards
set -euo pipefail
(($# >= 3)) || {
    echo "shard.sbatch: usage: sbatch --array=1-N shard.sbatch N OUT run|sweep [OPTIONS...]" >&2
    exit 1
}
n="$1" out="$2"
shift 2
bin="${EXPERIMENTS_BIN:?EXPERIMENTS_BIN: the experiments binary (scripts/slurm/submit sets it)}"
i="${SLURM_ARRAY_TASK_ID:?not a job array task: submit with sbatch --array=1-$n}"
threads=(--threads "${SLURM_CPUS_PER_TASK:-1}")
for a in "$@"; do
    [[ "$a" == --threads || "$a" == --threads=* ]] && threads=()
done
echo "shard $i/$n started $(date -u +%FT%TZ) on $(hostname): $bin $* --shard $i/$n --out $out ${threads[*]}"
status=0
"$bin" "$@" --shard "$i/$n" --out "$out" "${threads[@]}" || status=$?
echo "shard $i/$n finished $(date -u +%FT%TZ) with exit status $status"
exit "$status"

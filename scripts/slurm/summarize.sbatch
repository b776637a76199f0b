#!/usr/bin/env bash
# The last step of a sharded grid (docs/CLUSTER.md): OUT/summary.csv and OUT/report.md from
# every finished run, then the figures in OUT/figures. EXPERIMENTS_BIN names the binary.
#
#   sbatch --dependency=afterok:ARRAY_JOB summarize.sbatch OUT
#SBATCH --job-name=funnels-summary
set -euo pipefail
out="${1:?usage: sbatch summarize.sbatch OUT}"
bin="${EXPERIMENTS_BIN:?EXPERIMENTS_BIN: the experiments binary (scripts/slurm/submit sets it)}"
"$bin" summarize "$out"
"$bin" figures "$out"

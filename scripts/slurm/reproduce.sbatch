#!/usr/bin/env bash
# One shard of `ssw reproduce --seeds ...` per task of a Slurm job array: the task id is the
# shard, the array's task count the number of shards. Every shard writes its (seed,
# environment) units into the shared OUT; merge.sbatch, run after the array, writes the
# reports and the aggregate. Submit both with submit.sh, or by hand:
#
#   sbatch --array=0-9 scripts/slurm/reproduce.sbatch --seeds 0..5 --out /shared/ssw-results
#
# Arguments after the script are passed to `ssw reproduce` (give it --seeds and --out; add
# --preset, --env). SSW_BIN names the binary (default: target/release/ssw of the
# submission directory, built beforehand with `cargo build --release`).
#SBATCH --job-name=ssw-reproduce
#SBATCH --cpus-per-task=2
#SBATCH --time=02:00:00
#SBATCH --output=ssw-reproduce-%A_%a.out
set -euo pipefail
: "${SLURM_ARRAY_TASK_ID:?submit as a job array (sbatch --array=0-N)}"
: "${SLURM_ARRAY_TASK_COUNT:?this Slurm does not set SLURM_ARRAY_TASK_COUNT}"
cd "${SLURM_SUBMIT_DIR:-.}"
bin="${SSW_BIN:-target/release/ssw}"
exec "$bin" reproduce \
  --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}" \
  --threads "${SLURM_CPUS_PER_TASK:-1}" \
  "$@"

#!/usr/bin/env bash
# After every shard of reproduce.sbatch: each seed's report and the aggregate over seeds.
#   sbatch --dependency=afterok:<array job id> scripts/slurm/merge.sbatch --out /shared/ssw-results
#SBATCH --job-name=ssw-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=ssw-merge-%j.out
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
exec "${SSW_BIN:-target/release/ssw}" report "$@"

#!/usr/bin/env bash
# Submits the seed grid as a job array of SHARDS tasks and one merge job that runs when
# every task has succeeded. Run from the repository, on a filesystem every node shares:
#
#   cargo build --release
#   scripts/slurm/submit.sh SHARDS --seeds 0..5 --out /shared/ssw-results [--preset full]
#
# SHARDS between 1 and the number of (seed, environment) units (10 for 5 seeds and both
# environments; more shards than units leave some idle). Extra sbatch options (partition,
# account) go in SBATCH_OPTS. Prints the two job ids.
set -euo pipefail
shards=${1:?usage: submit.sh SHARDS --seeds A..B --out DIR [reproduce options]}
shift
out=""
prev=""
for a in "$@"; do
  [[ "$prev" == "--out" ]] && out="$a"
  prev="$a"
done
[[ -n "$out" ]] || { echo "submit.sh: pass --out DIR (the shards and the merge share it)" >&2; exit 2; }
here="$(cd "$(dirname "$0")" && pwd)"
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_OPTS:-} --array="0-$((shards - 1))" "$here/reproduce.sbatch" "$@")
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_OPTS:-} --dependency="afterok:${array%%;*}" --kill-on-invalid-dep=yes \
  "$here/merge.sbatch" --out "$out")
echo "array job ${array%%;*} (${shards} shards), merge job ${merge%%;*}"

#!/usr/bin/env bash
# Grade a class on SLURM: a job array of 4 shards (SLURM_ARRAY_TASK_ID picks the shard via
# --shard auto/4), then a merge job that starts when all of them succeeded:
#   jobid=$(sbatch --parsable examples/cluster/slurm-array.sbatch)
#   sbatch --dependency=afterok:$jobid --wrap "kinegrade merge grades/shard-0 grades/shard-1 grades/shard-2 grades/shard-3 --out grades/class"
# Run from the kit's checkout after `make install`; set KINEGRADE_SECRET in the environment.
#SBATCH --job-name=kinegrade
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --mem=6G
#SBATCH --time=02:00:00
#SBATCH --output=grades/slurm-%A_%a.log
set -euo pipefail
export PATH="$PWD/.venv/bin:$PATH"
kinegrade grade submissions --shard auto/4 --out "grades/shard-$SLURM_ARRAY_TASK_ID" --jobs "$SLURM_CPUS_PER_TASK"

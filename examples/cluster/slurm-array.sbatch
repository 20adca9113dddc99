#!/usr/bin/env bash
# Grade a class on SLURM: a job array of 4 shards (SLURM_ARRAY_TASK_ID picks the shard via
# --shard auto/N, N the array's size), then a merge job that starts when all of them succeeded.
# From the kit's checkout after `make install`, with KINEGRADE_SECRET set (sbatch passes the
# environment on; SUBMISSIONS and GRADES default to submissions/ and grades/; arguments after the
# script's name go to `kinegrade grade`, e.g. `--timeout 60`):
#   export KINEGRADE_SECRET=... SUBMISSIONS=submissions GRADES=grades
#   jobid=$(sbatch --parsable examples/cluster/slurm-array.sbatch)
#   sbatch --dependency=afterok:$jobid --kill-on-invalid-dep=yes --wrap ".venv/bin/kinegrade merge grades/shard-0 grades/shard-1 grades/shard-2 grades/shard-3 --out grades/class"
# The jobs run as the user who submits them: bubblewrap needs root (the kernels then drop to an
# unprivileged uid) or unprivileged user namespaces on the compute nodes.
#SBATCH --job-name=kinegrade
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --mem=6G
#SBATCH --time=02:00:00
#SBATCH --output=kinegrade-%A_%a.log
set -euo pipefail
# SLURM runs a copy of this script in the folder sbatch was called from: the kit's checkout.
cd "${SLURM_SUBMIT_DIR:?submit this script with sbatch}"
if [ ! -x .venv/bin/kinegrade ]; then
    echo "slurm-array: no .venv/bin/kinegrade in $PWD: call sbatch from the kit's checkout after make install" >&2
    exit 2
fi
grades="${GRADES:-grades}"
.venv/bin/kinegrade grade "${SUBMISSIONS:-submissions}" --shard "auto/$SLURM_ARRAY_TASK_COUNT" \
    --out "$grades/shard-$SLURM_ARRAY_TASK_ID" --jobs "$SLURM_CPUS_PER_TASK" "$@"

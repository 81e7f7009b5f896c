#!/usr/bin/env bash
# A Monte-Carlo evaluation across the nodes of a Slurm allocation: the dispersed cases are dealt
# to the MPI ranks in groups of 50, rank 0 writes the one report (flights.csv and summary.json
# equal a one-process run's but for the timings).
#
#   sbatch tools/slurm/evaluate.sbatch models/ddpg_landing/policy.pt 10000 runs/evaluation_10k
#
# What matters: ranks x threads per rank <= the cores of a node. One rank per core with
# --threads 1 scales best here (2 ranks x 1 thread: 98 % parallel efficiency against one
# process; 1 rank x 2 threads: 87 %, BENCHMARKS.md). More ranks than groups of 50 cases leave
# ranks idle: 10,000 cases are 200 groups.
#SBATCH --job-name=titanrl-evaluate
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=32
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=titanrl-evaluate-%j.log
set -euo pipefail
policy="${1:?policy file}"
cases="${2:-1000}"
out="${3:-runs/evaluation_${SLURM_JOB_ID:-local}}"
cd "${SLURM_SUBMIT_DIR:-.}"
export OMP_NUM_THREADS=1
# srun starts the ranks through Slurm's PMI; `mpirun` from Open MPI also works inside the job
srun --cpu-bind=cores build/titanrl evaluate --policy "$policy" --scenarios nominal,dispersed \
  --episodes "$cases" --threads 1 --plot-format png --out "$out"

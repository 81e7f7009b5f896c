#!/usr/bin/env bash
# A training sweep across the nodes of a Slurm allocation: each (configuration, seed) trial
# trains and evaluates on one rank; rank 0 writes trials.csv, summary.csv and report.html.
# Submitting it again with the same arguments resumes a sweep that ran out of time.
#
#   sbatch tools/slurm/sweep.sbatch configs/sweeps/caps.toml runs/sweep_caps
#
# What matters: one task per trial and one CPU per task (training.threads = 1, the
# deterministic mode); more tasks than trials leave tasks idle (2 configurations x 3 seeds = 6
# tasks). --time must cover the slowest rank's trials: ceil(trials / tasks) x (the budget's
# wall_s + the evaluation), plus the start. The output directory must be on a file system that
# every node sees.
#SBATCH --job-name=titanrl-sweep
#SBATCH --nodes=1
#SBATCH --ntasks=6
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=titanrl-sweep-%j.log
set -euo pipefail
spec="${1:?sweep file}"
out="${2:?sweep directory}"
cd "${SLURM_SUBMIT_DIR:-.}"
export OMP_NUM_THREADS=1
# srun starts the ranks through Slurm's PMI; `mpirun` from Open MPI also works inside the job
srun --cpu-bind=cores build/titanrl sweep --spec "$spec" --out "$out"

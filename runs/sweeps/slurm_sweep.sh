#!/bin/bash
# A sweep on a Slurm cluster: submit with `sbatch runs/sweeps/slurm_sweep.sh` from the repository
# (set SWEEP and OUT below, or `sbatch --export=ALL,SWEEP=...,OUT=... runs/sweeps/slurm_sweep.sh`).
#
# Every rank runs members (groups of GROUP ranks each; members are handed to groups as they
# become free).  Slurm signals the job steps 5 minutes before the time limit (--signal): the
# running members stop after their current time step, write their files and a checkpoint, and
# the summary holds every member that finished.  Submitting the same script again skips the
# completed members and runs the others (add --retry-failed to retry the failed ones).
#
#SBATCH --job-name=tts-sweep
#SBATCH --ntasks=32                  # ranks in all; members run GROUP ranks each
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --signal=TERM@300            # SIGTERM to the job steps 300 s before the time limit
#SBATCH --output=%x-%j.out

set -euo pipefail
SWEEP=${SWEEP:-runs/sweeps/cruise_tau.toml}
OUT=${OUT:-results/$(basename "$SWEEP" .toml)}
GROUP=${GROUP:-1}                    # ranks per member: 1 for the paper's 2-20 element scenes

export OMP_NUM_THREADS=1             # one core per rank (numba and BLAS threads off)
# The environment of README "On a cluster": .venv with petsc4py, mpi4py (built against this
# cluster's MPI), h5py, numba.  Load the cluster's MPI module first if it needs one, e.g.
#   module load openmpi
srun .venv/bin/tts-petsc sweep "$SWEEP" -o "$OUT" --group-size "$GROUP"
# Without srun's MPI support (srun --mpi=list shows none): mpiexec -n "$SLURM_NTASKS" .venv/bin/tts-petsc ...

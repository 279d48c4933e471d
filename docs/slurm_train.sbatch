#!/bin/bash
# PAID-ViT (G3) on SPEED+ with DDP over 2 nodes × 8 GPUs, pre-emptible and requeueing.
# Submit: sbatch docs/slurm_train.sbatch   (edit DATA, RUN_DIR and the #SBATCH lines first)
#
# One srun task per node starts torchrun, which starts 8 training processes (one per GPU).
# Five minutes before the time limit SLURM sends SIGUSR1 to this script; the trap passes
# SIGTERM down (srun → torchrun → every rank), the ranks agree on the stop at the next
# step, rank 0 writes checkpoints/last.pt, and the job requeues itself. The requeued job
# finds last.pt and continues with --resume, at the same batch of the same epoch.
#SBATCH --job-name=paidvit-g3
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --gpus-per-node=8
#SBATCH --cpus-per-task=64
#SBATCH --mem=0
#SBATCH --time=24:00:00
#SBATCH --signal=B:USR1@300
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=%x-%j.out

set -euo pipefail

DATA=/datasets/speedplusv2            # the SPEED+ root (camera.json, synthetic/, lightbox/, sunlamp/)
RUN_DIR=$PWD/runs/g3-2x8              # shared filesystem, the same path on every node
CONFIG=configs/g3.yaml
source .venv/bin/activate              # the environment with paidvit installed (pip install -e .)

if [[ -f "$RUN_DIR/checkpoints/last.pt" ]]; then
    ARGS=(train --resume "$RUN_DIR")
else
    ARGS=(train --config "$CONFIG" --data "$DATA" --out "$RUN_DIR")
fi

HEAD_NODE=$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)
export OMP_NUM_THREADS=8               # per rank: 64 CPUs / 8 ranks; data workers add to this

srun --kill-on-bad-exit=1 torchrun \
    --nnodes="$SLURM_NNODES" --nproc_per_node=8 \
    --rdzv_backend=c10d --rdzv_endpoint="$HEAD_NODE:29500" --rdzv_id="$SLURM_JOB_ID" \
    -m paidvit "${ARGS[@]}" &
TRAIN_PID=$!

requeue() {
    echo "$(date) time limit near: stopping at the next step and requeueing"
    kill -TERM "$TRAIN_PID" 2>/dev/null || true
    wait "$TRAIN_PID" || true
    scontrol requeue "$SLURM_JOB_ID"
    exit 0
}
trap requeue USR1

wait "$TRAIN_PID"

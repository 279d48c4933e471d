# The synthetic lab on a GPU (`make lab` / `paidvit lab` on a CUDA device): the GPU demo's
# ViT-S/16 at 224 on full-SO(3) data for a wall-clock budget (minutes to hours). Random
# init (demo_gpu.yaml's backbone).
_base_: demo_gpu.yaml
train:
  ema_decay: 0.9995
eval: {domains: [validation, lightbox, sunlamp]}

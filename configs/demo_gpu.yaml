# The GPU demo recipe (`make demo` / `paidvit demo` on a CUDA device): the full PAID-ViT
# (G3) on full-SO(3) synthetic data, ViT-S/16 at 224 px from random init. Untested on a
# GPU so far (no GPU was available while it was written): see docs/demo.md. Random init.
_base_: g3.yaml
model:
  backbone: {name: vit_small_patch16_224, pretrained: false, img_size: 224, drop_path_rate: 0.1}
train:
  batch_size: 64
  base_lr: 2.0e-4
  warmup_epochs: 1.0
  ema_decay: 0.999
  log_every_steps: 50
  ckpt_every_steps: 1000
  val_every_epochs: 1
data: {num_workers: 8}
eval: {batch_size: 128, domains: [validation]}

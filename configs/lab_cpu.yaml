# The synthetic lab on a CPU (`make lab` / `paidvit lab` without a GPU): the CPU demo's
# model and objective (G3) at 128 px on full-SO(3) data for hours; `paidvit lab` sets
# train.max_steps/epochs from the budget. A checkpoint every 200 steps (~3 min on 2 cores).
# Random init (demo_cpu.yaml's backbone).
_base_: demo_cpu.yaml
model:
  backbone: {img_size: 128}
train:
  warmup_epochs: 0.5
  ema_decay: 0.998
  log_every_steps: 20
  ckpt_every_steps: 200
eval: {domains: [validation, lightbox, sunlamp]}

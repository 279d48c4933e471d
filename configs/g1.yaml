# G1: G0 + the coarse mask branch (BCE + Dice).
_base_: g0.yaml
model: {mask_head: true}
loss: {mask: 1.0}

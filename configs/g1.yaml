# G1: G0 + the coarse mask branch (BCE + Dice).
_base_: g0.yaml
model: {mask_head: true}
loss: {mask: 1.0}
# A quarter of the training crops cover the whole image, so the mask head learns to find the
# target for detector-free two-pass inference (inherited by g2, g3, t1_raw_z, t3_s_l, tiny).
data: {wide_crop_prob: 0.25}

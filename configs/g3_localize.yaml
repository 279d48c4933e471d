# G3-localize: the full PAID-ViT (G3) trained also for detector-free localisation.
# A quarter of the training crops cover the whole image (the target about 3x smaller in the
# input), so the mask head learns to find the target for the two-pass inference of
# `paidvit predict` and `evaluate`/`submit --boxes mask`. Not a rung of the paper's ladder
# (docs/conventions.md §8): the ladder's G1-G3 train on tight crops only.
_base_: g3.yaml
data: {wide_crop_prob: 0.25}

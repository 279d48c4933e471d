# G0: ViT + CLS pose head (FastPose-style); L_rot + L_trans + Smooth-L1 L_mid.
_base_: base.yaml
model:
  idtd: false
  token_source: T1-raw-z   # no IDTD: the pose reads the raw CLS token
  paup: false
  spm: {p: 0.0}
  nll: false
  mask_head: false
  illum_head: false
loss: {mask: 0.0, illum: 0.0, orth: 0.0, ppc: 0.0, se2: 0.0}
data: {paired_views: false, se2_view: false}
augment:
  fpm: {p: 0.0}

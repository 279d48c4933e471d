# G3: the full PAID-ViT = G2 + PPC, FPM, SE(2) consistency and the illumination head.
_base_: g2.yaml
model: {illum_head: true}
loss: {ppc: 1.0, se2: 1.0, illum: 1.0}
data: {paired_views: true, se2_view: true}
augment:
  fpm: {p: 0.5}

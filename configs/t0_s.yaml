# Token-source diagnostic T0-s: the full model (G3, pose read from the IDTD structure stream)
# at the token-source rows' 50 epochs, the reference for t1_raw_z.yaml and t3_s_l.yaml.
_base_: g3.yaml
train: {epochs: 50}

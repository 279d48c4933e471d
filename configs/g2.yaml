# G2: G1 + IDTD, PAUP, SPM, L_orth and heteroscedastic NLL.
_base_: g1.yaml
model:
  idtd: true
  token_source: T0-s
  paup: true
  spm: {p: 0.15, beta: 4.0}
  nll: true
loss: {orth: 1.0}

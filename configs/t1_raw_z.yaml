# Token-source diagnostic T1-raw-z: the full model, pose read from the raw transformer tokens.
# Trained for 50 epochs, as the paper's token-source rows.
_base_: g3.yaml
model: {token_source: T1-raw-z}
train: {epochs: 50}

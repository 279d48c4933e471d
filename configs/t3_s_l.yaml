# Token-source diagnostic T3-s+l: the full model, structure and illumination streams mixed.
# Trained for 50 epochs, as the paper's token-source rows.
_base_: g3.yaml
model: {token_source: T3-s+l}
train: {epochs: 50}

# Token-source diagnostic T1-raw-z: the full model, pose read from the raw transformer tokens.
_base_: g3.yaml
model: {token_source: T1-raw-z}

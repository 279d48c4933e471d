# Token-source diagnostic T3-s+l: the full model, structure and illumination streams mixed.
_base_: g3.yaml
model: {token_source: T3-s+l}

# fbe+fixed2d = fbe+fixed2d: FBE with 2D-map identification.
defaults: [_base, _self_]
name: fbe+fixed2d

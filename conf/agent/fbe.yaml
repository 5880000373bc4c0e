# fbe = fbe+fixed3d: nearest frontier (FBE), fused-3D identification.
defaults: [_base, _self_]
name: fbe

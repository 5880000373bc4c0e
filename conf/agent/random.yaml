# random = random+fixed3d: a random corner goal every decision, fused-3D identification.
defaults: [_base, _self_]
name: random

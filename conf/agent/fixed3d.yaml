# fixed3d = corners+fixed3d: corner rotation, fused-3D identification, tau 0.85 (Table 4).
defaults: [_base, _self_]
name: fixed3d

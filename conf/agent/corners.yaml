# corners = corners+fixed3d: Stubborn's fixed corner rotation, fused-3D identification.
defaults: [_base, _self_]
name: corners

# random+fixed2d = random+fixed2d: random corners with 2D-map identification.
defaults: [_base, _self_]
name: random+fixed2d

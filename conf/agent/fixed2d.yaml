# fixed2d = corners+fixed2d: corner rotation, 2D-map identification (SemExp-style, Table 4).
defaults: [_base, _self_]
name: fixed2d

# Network widths (navfusion/rl/networks.py): hidden = each head's shared layer (the
# release's 256), feature = the PointNet and map features (the paper's 256).
hidden: 256
feature: 256

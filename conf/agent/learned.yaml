# The learned exploration and identification policies (PPO, issue 5); needs checkpoint=PATH.
defaults: [_base, _self_]
name: learned

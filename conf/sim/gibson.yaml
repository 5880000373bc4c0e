# Gibson's 6 goal categories (chair, couch, potted plant, bed, toilet, tv); otherwise as mp3d.
defaults:
  - mp3d
  - _self_
category_set: gibson6

# Ablation: no HEI reward (the human only minimises metabolic energy); the slot logs 0.
# Everything else as reward=hei.
defaults:
  - base
  - _self_
terms:
  hei:
    name: none
    weight: 0.0

# Ablation (paper App. "Alternative HEI rewards"): assist maximisation in the HEI slot;
# everything else as reward=hei.
defaults:
  - base
  - _self_
terms:
  hei:
    name: assist
    weight: 0.1
    form: exponential    # mean over sides of 0.5 exp(max(0, P_k) / (5 k))
    z_scale: 5.0

# Ablation (paper App. "Alternative HEI rewards"): assist maximisation in the HEI slot;
# everything else as reward=hei.
defaults:
  - base
  - _self_
terms:
  hei:
    name: assist
    weight: 0.1
    form: linear         # the paper's: mean over sides of max(0, P_k) / (5 k); exponential: the authors' code
    z_scale: 5.0

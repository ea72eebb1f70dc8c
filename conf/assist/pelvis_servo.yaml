# Yu, Turk and Liu 2018 ("Learning symmetric and low-energy locomotion"): a lateral pelvis
# position servo plus a forward velocity servo only (no orientation or height spring); the
# same component as root_spring with those gains at 0.
name: root_spring
kp_lateral: 2000.0
kp_vertical: 0.0
kv_linear: 400.0
kv_forward: 2000.0
kp_rotation: 0.0
kv_rotation: 0.0
episode_decay_s: 6.0
episode_floor: 0.0
decay: 0.75
length_frac: 0.7
min_interval: 10
off_below: 1.0
min_terms: {}

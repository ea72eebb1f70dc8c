# SIMBICON-style balance feedback on the reference targets (exoplore/sim/balance.py): a
# departure from the paper that gives the zero-residual controller some balance of its own.
name: simbicon
c_v: 0.3
c_d: 0.0
d0_fwd: 0.0
c_v_lat: 0.3
c_d_lat: 0.5
c_ankle: 0.1
world_thigh: true
max_offset: 0.5

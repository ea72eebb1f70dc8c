# Samsung GEMS hip exoskeleton, delayed output feedback (docs/method.md sec. 6): the schema's
# settings (exoplore/config.py ExoConfig: kappa [0, 21] N m, delay [0, 0.5] s, 1.7 kg pelvis and
# 0.3 kg thigh masses), which the samplers draw from in training and sample.py's default design box.
# Override as any key: exo.kappa=[0,15] exo.pelvis_mass=2.0

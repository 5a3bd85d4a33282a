# The thesis's robot with force feedback, F = K F_hat: the base adds K times the
# estimated push (Section V). YAML works as TOML does. Check: ropod check examples/force-feedback.yaml
law: force-feedback
force_gain: 1.0              # K, > 0: the push feels (1 + K) times lighter in mass and friction
observer:
  bandwidth_hz: 1.0          # Hz
  order: 1
# the real base (Table I), so that eqs. (20)/(34) are checked against it, not against the nominal
real:
  x: {mass: 36.5, damping: 1.852, coulomb: 26.870}     # kg, N s/m, N
  y: {mass: 36.5, damping: 1.126, coulomb: 26.167}
  phi: {mass: 0.73, damping: 0.119, coulomb: 4.686}    # kg m^2, N m s/rad, N m

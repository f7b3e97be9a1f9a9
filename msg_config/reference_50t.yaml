# The reference scenario, with the BEM water model (issue 12, docs/physics.md section 10):
# the default since docs/validation.md section 0 measured it closer to the source (node 6
# over the five speeds: RMS 0.057 m against 0.093 m for the coefficient model). The
# source's coefficient model is one key away: reference_50t_coefficients.yaml (the same
# file without hydro.model and hydro.database). Under bem the two added-mass coefficients
# are not used and the damping ratios are additional viscous damping.
# Reference case of the source (JIANG et al.): 15 ribbon pontoons of 6.7 m (100.5 m),
# hinge free play 0.01*pi rad, added mass 1.8 m, added pitch inertia 28 %,
# damping coefficients 0.28 (heave) and 0.40 (pitch), a 50 t load.
# Values the source does not give are documented in README.md ("Model defaults").
bridge:
  pontoons: 15                 # count
  pontoon_length: 6.7          # m, bay length along the bridge axis
  pontoon_width: 8.1           # m, beam B (across the bridge)
  pontoon_depth: 1.2           # m, hull depth D, keel to deck
  pontoon_mass: 5440.0         # kg, structural mass of one bay
  pontoon_pitch_inertia: null  # kg m^2 about the centroid; null = m (l^2 + D^2) / 12
  centroid_height: 0.6         # m above the keel
  hinge_height: 1.2            # m above the keel (deck-level connectors)
  hinge_play: 0.031415926535897934  # rad, alpha0 = 0.01*pi (1.8 deg)
  # ends: free | pinned | {stiffness: N/m, damping: N s/m}; ramp bays resting on the
  # abutments, modelled as stiff vertical spring-dampers (an assumption, see README)
  left_end: {stiffness: 1.0e7, damping: 2.0e5}
  right_end: {stiffness: 1.0e7, damping: 2.0e5}
water:
  density: 1025.0              # kg/m^3 (1000 for fresh water)
  buoyancy: nonlinear          # nonlinear (emergence/submergence) | linear
hydro:
  model: bem                             # coefficients | bem (docs/physics.md section 10)
  database: hydro/reference_deep.npz     # relative to this file's folder; deep water, 15 pontoons
  added_mass_coefficient: 1.8            # 1, dm = c m (not used under bem)
  added_pitch_inertia_coefficient: 0.28  # 1, dI = c I (not used under bem)
  heave_damping_ratio: 0.28              # 1, mu_y
  pitch_damping_ratio: 0.40              # 1, mu_theta
  damping_model: critical_fraction       # critical_fraction | per_unit_mass
vehicle:
  mass: 50000.0                # kg
  model: moving_mass           # moving_mass | moving_force
  footprint: 0.0               # m, load length (0 = point load)
  speed: 10.0                  # m/s
  start_x: 0.0                 # m, deck abscissa at t = 0
solver:
  dt: 0.001                    # s, fixed step
# Crossing-class thresholds of this bridge under this water (core/crossing_limits.py;
# absent keys keep the defaults; README.md "Crossing classes", docs/validation.md
# section 0c): the dynamic excess ahead (m) at caution / risk / halt. Under bem the
# heavily water-loaded, radiation-damped bridge lags the load by 5.4-6.4 cm below its
# 4.86 m/s wave speed (2 to 4 m/s); caution at 7 cm sits above that plateau and below
# its growth past the wave speed (7.3, 8.0 cm at 5, 6 m/s); risk at 10 cm below 9 m/s's
# 11.6 cm; halt stays 15 cm.
crossing:
  excess_ahead_m: [0.07, 0.10, 0.15]

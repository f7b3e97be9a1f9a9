# A column of four 50 t vehicles at the doctrine's normal-class spacing (30.5 m, front to
# front), the lead entering the bridge at t = 0 (simulate/sweep --vehicles this file).
vehicles:
  - {mass: 50000.0, start_x: 0.0}
  - {mass: 50000.0, start_x: -30.5}
  - {mass: 50000.0, start_x: -61.0}
  - {mass: 50000.0, start_x: -91.5}

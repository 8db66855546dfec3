# Paper Sec. 5.2, target C.
name: target_c
target:
  mass: 1200.0
  com: [0.55, 0.47, 0.53]
  inertia: [[210, -5, 6], [-5, 190, -3], [6, -3, 230]]
  linear_velocity: [-0.12, 0, 0.005]
  angular_velocity: [-0.05, 0.10, 0.12]

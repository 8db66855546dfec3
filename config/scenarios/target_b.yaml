# Paper Sec. 5.2, target B.
name: target_b
target:
  mass: 800.0
  com: [0.45, 0.52, 0.48]
  inertia: [[140, 3, -2], [3, 155, 4], [-2, 4, 130]]
  linear_velocity: [-0.08, 0.005, 0]
  angular_velocity: [0.10, -0.05, 0.08]

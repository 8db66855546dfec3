# Paper Sec. 5.2, target A.
name: target_a
target:
  mass: 1000.0
  com: [0.5, 0.5, 0.5]
  inertia: [[166.7, 0, 0], [0, 166.7, 0], [0, 0, 166.7]]
  linear_velocity: [-0.1, 0, 0]
  angular_velocity: [0.15, 0.04, 0.04]

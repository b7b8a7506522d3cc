name: double_pendulum_swing
description: the double pendulum released from a large swing, uncontrolled (energy conserved)
plant: double_pendulum
initial:
  q: [1.2, -0.6]
  v: [0.0, 0.5]
run:
  duration: 10.0
  record_period: 0.01

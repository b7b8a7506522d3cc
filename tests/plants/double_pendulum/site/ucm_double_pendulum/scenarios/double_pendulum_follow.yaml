# A written objective on the double pendulum: the elbow angle follows A sin(w t), pushed by an
# elbow motor only (the shoulder gets the no-control row). From elbow(0) = 0.2 rad at rest the
# error obeys phi'' + 4 phi' + 4 phi = 0: phi(t) = (phi0 + (phi0' + 2 phi0) t) e^(-2t).
name: double_pendulum_follow
description: 'Written objective: the elbow follows 0.3 sin(2t) (c=4, k=4), elbow motor only'
plant: double_pendulum
initial:
  q: [0.5, 0.2]
  v: [0.0, 0.0]
control:
  law: constraints
  actuated: [elbow]
  params: {A: 0.3, w: 2.0}
  constraints:
    - holonomic: 'q[elbow] - A*sin(w*t)'
      c: 4.0
      k: 4.0
      label: follow
run: {duration: 20.0, record_period: 0.01}

# A written objective on the Ex. 1 Toda lattice (docs/objectives.md): mass 51 follows
# A sin(w t), pushed by its own actuator only; the other masses get no control (the
# no-control rows N M q'' = N F). From q51(0) = 3 the error obeys phi'' + 4 phi' + 4 phi = 0:
# phi(t) = (phi0 + (phi0' + 2 phi0) t) e^(-2t), then stays at round-off.
name: lattice_follow_sine
description: 'Written objective: Ex. 1 lattice, mass 51 follows 0.5 sin(2t) (c=4, k=4)'
plant: lattice
lattice: {n: 101, boundary: fixed-fixed, masses: 1.0, kinds: 6, a: 2.0, b: 1.0}
initial:
  q: {51: 3.0}
control:
  law: constraints
  actuated: [m51]
  params: {A: 0.5, w: 2.0}
  constraints:
    - holonomic: 'q[m51] - A*sin(w*t)'
      c: 4.0
      k: 4.0
      label: follow
run: {duration: 25.0, record_period: 0.01}

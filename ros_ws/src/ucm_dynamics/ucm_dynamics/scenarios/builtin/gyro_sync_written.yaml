# Ex. 1's synchronisation (gyro_ex1_sine_chain) written as constraints (docs/objectives.md):
# e_i = theta_m - theta_i held by e'' + c e' + k e = 0 with c = 1, k = 2, the slaves
# actuated, the master not (its no-control row). The force equals the built-in `sync` law.
name: gyro_sync_written
description: 'Written objective: Ex. 1 gyros, slaves synchronised to the master (c=1, k=2)'
plant: gyros
gyros:
  form: sleeping
  master:
    params: [10.5, 1.0, 0.5, 0.02, 38.7, 2.2, 1.0]
    initial: [-1.0, 0.5, 0.0]
  slaves:
    params:
      - [10.0, 1.0, 0.5, 0.05, 35.5, 2.0, 1.0]
      - [10.5, 1.0, 0.5, 0.04, 38.5, 2.1, 2.0]
      - [10.0, 1.0, 0.5, 0.03, 35.8, 2.05, 1.5]
      - [10.5, 1.0, 0.45, 0.045, 36.0, 2.05, 1.7]
    initial:
      - [0.5, 1.0, 0.0]
      - [1.0, -0.5, 0.0]
      - [0.5, 1.0, 0.0]
      - [0.5, 0.5, 0.0]
  coupling:
    kind: chain
    types: [sine]
    params: [[2.0], [1.5], [2.5]]
control:
  law: constraints
  actuated: [slave1, slave2, slave3, slave4]
  constraints:
    - {holonomic: 'q[master] - q[slave1]', c: 1.0, k: 2.0, label: e1}
    - {holonomic: 'q[master] - q[slave2]', c: 1.0, k: 2.0, label: e2}
    - {holonomic: 'q[master] - q[slave3]', c: 1.0, k: 2.0, label: e3}
    - {holonomic: 'q[master] - q[slave4]', c: 1.0, k: 2.0, label: e4}
integrator: {method: DOP853, rtol: 1.0e-9, atol: 1.0e-12}
run: {duration: 200.0, record_period: 0.01}

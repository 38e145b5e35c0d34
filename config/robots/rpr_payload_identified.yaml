# The model rpr-identify found for rpr_payload from its excitation run (python -m rpr_sim.tools.identify_loop:
# rpr-identify runs/identification/excitation/bag --robot rpr --out identified.yaml), shipped for the
# identification_heldout_identified scenario; the scenario test identifies it again and uses its own.
name: rpr_payload_identified
description: 'identified by rpr-identify from the identification_excitation_payload run (prior: rpr)'
gravity: [0, 0, -9.81]
lengths: {l0: 3/20, l1: 2/5, l2: 3/10, l3: 4/25}
dh:
- {frame: b-1, a: 0, alpha: pi/2, d: l0, theta: 0}
- {frame: 1-2, a: l1, alpha: -pi/2, d: 0, theta: q1}
- {frame: 2-3, a: 0, alpha: -pi/2, d: q2 + l2, theta: -pi/2}
- {frame: 3-ee, a: l3, alpha: 0, d: 0, theta: q3 - pi/2}
links:
- name: link1
  mass: 1.9999994098927616
  com: [0.20034815518735222, -3.758094534784233e-05, -3.7247073157109892e-09]
  inertia:
    shape: tensor
    matrix:
    - [0.0015274272073314455, -1.5065990983102805e-05, -8.942127778042884e-09]
    - [-1.5065990983102805e-05, 0.031645234514436085, -7.450544040675296e-09]
    - [-8.942127778042884e-09, -7.450544040675296e-09, 0.03316844533836247]
- name: link2
  mass: 2.0812035241622775
  com: [0.0005839625998876082, -3.5792774588260362e-09, 0.1559134792893764]
  inertia:
    shape: tensor
    matrix:
    - [0.011087828823934644, -7.452946192839241e-09, 0.00018948122138189448]
    - [-7.452946192839241e-09, 0.011617209080635994, -8.611684388963185e-09]
    - [0.00018948122138189448, -8.611684388963185e-09, 0.0005335013236425551]
- name: link3
  mass: 0.7185524705334079
  com: [0.002724511784961918, -0.12242179516196725, 0.0017093591445125316]
  inertia:
    shape: tensor
    matrix:
    - [0.00248417891551639, 0.00015748012956251462, -3.9166982246839655e-05]
    - [0.00015748012956251462, 0.00030219371343468717, 0.0004786576046642569]
    - [-3.9166982246839655e-05, 0.0004786576046642569, 0.0025925758436839367]
joints:
  names: [joint1, joint2, joint3]
  position_lower: [-pi, -0.25, -2.0]
  position_upper: [pi, 0.25, 2.0]
  velocity_limit: [5.0, 1.0, 5.0]
  effort_limit: [60.0, 150.0, 20.0]
  viscous_friction: [0.0, 0.0, 0.0004395765367901296]
  coulomb_friction: [0.0003564167662187336, 0.0006180866185548056, 0.0]
  coulomb_smoothing: 0.001
  stop_stiffness: [0.0, 1.0e5, 0.0]
  stop_damping: [0.0, 1.0e3, 0.0]
ik: rpr_closed_form

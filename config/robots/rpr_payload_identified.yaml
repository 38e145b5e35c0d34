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
  mass: 2.00000015192773
  com: [0.20034775562314158, -3.711176792606078e-05, -2.7382190714907584e-09]
  inertia:
    shape: tensor
    matrix:
    - [0.001527428813414729, -1.4874262451192025e-05, -7.0734023526554515e-09]
    - [-1.4874262451192025e-05, 0.03164483304286389, -1.281928826078121e-08]
    - [-7.0734023526554515e-09, -1.281928826078121e-08, 0.03316804548131182]
- name: link2
  mass: 2.0811987651485406
  com: [0.0005841247741367311, 1.2232123312842264e-09, 0.15591292335617948]
  inertia:
    shape: tensor
    matrix:
    - [0.011088120903462104, -9.763534825293755e-09, 0.00018953814782553512]
    - [-9.763534825293755e-09, 0.011617499254907036, -5.399321434814719e-09]
    - [0.00018953814782553512, -5.399321434814719e-09, 0.0005334994163432669]
- name: link3
  mass: 0.7185561920306722
  com: [0.0027244687727015723, -0.12242107743533294, 0.0017098322280142196]
  inertia:
    shape: tensor
    matrix:
    - [0.0024841679970826775, 0.00015747783752488665, -3.9172698926938776e-05]
    - [0.00015747783752488665, 0.0003022771639485272, 0.0004786626656237037]
    - [-3.9172698926938776e-05, 0.0004786626656237037, 0.002592642572734687]
joints:
  names: [joint1, joint2, joint3]
  position_lower: [-pi, -0.25, -2.0]
  position_upper: [pi, 0.25, 2.0]
  velocity_limit: [5.0, 1.0, 5.0]
  effort_limit: [60.0, 150.0, 20.0]
  viscous_friction: [0.0, 0.0, 0.0004395422563593152]
  coulomb_friction: [0.00036373796919209246, 0.0006248642068538498, 0.0]
  coulomb_smoothing: 0.001
  stop_stiffness: [0.0, 1.0e5, 0.0]
  stop_damping: [0.0, 1.0e3, 0.0]
ik: rpr_closed_form

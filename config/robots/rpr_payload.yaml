# The report's arm (rpr.yaml, every key of it) carrying a tool its controllers do not know: a scenario
# runs the plant with this robot and the controller with `controller: {robot: rpr}` (docs/payload.md).
base: rpr
name: rpr_payload
description: Revolute-Prismatic-Revolute arm of the report with a 0.2 kg tool on the last link

# A rigid body fixed to the last link (link3, 0.6 kg): a 0.2 kg box of 8 x 4 x 4 cm (a third of the
# link's mass), its centre 4 cm beyond the flange along the link, 1 cm sideways and 1.5 cm along the
# joint 3 axis. com in the end-effector frame `ee` (x along the link, outward; z along joint 3's axis);
# inertia about that centre in ee axes: m/12 (b^2 + c^2) per axis of the box.
payload:
  name: tool
  mass: 0.2                              # kg
  com: [0.04, 0.01, 0.015]               # m, end-effector frame
  inertia: [5.333e-5, 1.3333e-4, 1.3333e-4]   # kg m^2 about the COM: Ixx, Iyy, Izz (or a 3x3 list of lists)

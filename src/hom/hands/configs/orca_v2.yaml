# ORCA hand V2 (right), MIT. The description is found through the hand search path
# (HOM_HAND_PATH or --hand-path); its files are not part of hom.
name: orca_v2
description: orca_v2/orcahand_right.urdf
# The palm is not the URDF root (stand -> right_wrist -> palm): hom keeps the palm's subtree.
palm: R-Carpals_8d1f1041
effort_limit: 2.0        # N*m per finger joint (upstream's 100 is a placeholder)
fingers:                 # thumb -> pinky; body = the link that touches the object
  - name: thumb
    body: T-DP_b7429e50
    joints: [right_t-cmc, right_t-abd, right_t-mcp, right_t-pip]
  - name: index
    body: I-FingerTipAssembly_ec49c16c
    joints: [right_i-abd, right_i-mcp, right_i-pip]
  - name: middle
    body: M-FingerTipAssembly_34afb748
    joints: [right_m-abd, right_m-mcp, right_m-pip]
  - name: ring
    body: M-FingerTipAssembly_424a8e75
    joints: [right_r-abd, right_r-mcp, right_r-pip]
  - name: pinky
    body: P-FingerTipAssembly_cd219176
    joints: [right_p-abd, right_p-mcp, right_p-pip]
healthy:                 # rad; the planner's gentle pull (eq. 2, w_healthy)
  right_t-cmc: -0.2
  right_t-abd: 0.5
  right_t-mcp: 0.5
  right_t-pip: 0.5
  right_i-abd: 0.0
  right_i-mcp: 0.6
  right_i-pip: 0.6
  right_m-abd: 0.0
  right_m-mcp: 0.6
  right_m-pip: 0.6
  right_r-abd: 0.0
  right_r-mcp: 0.6
  right_r-pip: 0.6
  right_p-abd: 0.0
  right_p-mcp: 0.6
  right_p-pip: 0.6
pregrasp:   # near pinching the cylinder with fingers 1 and 2 (distances 12.3, 9.2 mm)
  palm_in_object:   # palm pose in the cylinder frame (centre, z up)
    xyz: [-0.063083, 0.056153, 0.110947]
    rpy: [-3.131138, 0.069859, 1.613463]
  joints:
    right_p-abd: 0.00000
    right_p-mcp: 0.60000
    right_p-pip: 0.60000
    right_r-abd: 0.00000
    right_r-mcp: 0.60000
    right_r-pip: 0.60000
    right_m-abd: 0.00000
    right_m-mcp: 0.60000
    right_m-pip: 0.60000
    right_i-abd: -0.27236
    right_i-mcp: 1.25820
    right_i-pip: 0.88336
    right_t-cmc: -0.63298
    right_t-abd: 0.80813
    right_t-mcp: -0.21982
    right_t-pip: 1.19165

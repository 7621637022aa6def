# Wuji hand (right). The description is found through the hand search path
# (HOM_HAND_PATH or --hand-path); its files are not part of hom.
name: wuji
description: wuji/right.urdf
palm: palm_link
effort_limit: 1.0        # N*m (upstream: 0.3-1.0)
fingers:                 # finger1 = thumb ... finger5 = pinky; tip links are welded to link4
  - name: thumb
    body: finger1_link4
    joints: [finger1_joint1, finger1_joint2, finger1_joint3, finger1_joint4]
  - name: index
    body: finger2_link4
    joints: [finger2_joint1, finger2_joint2, finger2_joint3, finger2_joint4]
  - name: middle
    body: finger3_link4
    joints: [finger3_joint1, finger3_joint2, finger3_joint3, finger3_joint4]
  - name: ring
    body: finger4_link4
    joints: [finger4_joint1, finger4_joint2, finger4_joint3, finger4_joint4]
  - name: pinky
    body: finger5_link4
    joints: [finger5_joint1, finger5_joint2, finger5_joint3, finger5_joint4]
healthy:
  finger1_joint1: 0.8
  finger1_joint2: 0.3
  finger1_joint3: 0.4
  finger1_joint4: 0.4
  finger2_joint1: 0.6
  finger2_joint2: 0.0
  finger2_joint3: 0.6
  finger2_joint4: 0.5
  finger3_joint1: 0.6
  finger3_joint2: 0.0
  finger3_joint3: 0.6
  finger3_joint4: 0.5
  finger4_joint1: 0.6
  finger4_joint2: 0.0
  finger4_joint3: 0.6
  finger4_joint4: 0.5
  finger5_joint1: 0.6
  finger5_joint2: 0.0
  finger5_joint3: 0.6
  finger5_joint4: 0.5
pregrasp:   # near pinching the cylinder with fingers 1 and 2 (distances 12.2, 12.2 mm)
  palm_in_object:   # palm pose in the cylinder frame (centre, z up)
    xyz: [-0.059173, 0.047127, 0.108542]
    rpy: [3.097614, -0.101158, 0.000580]
  joints:
    finger1_joint1: 0.50917
    finger1_joint2: 0.25683
    finger1_joint3: 0.09941
    finger1_joint4: -0.19924
    finger2_joint1: 1.28986
    finger2_joint2: -0.14404
    finger2_joint3: 1.28816
    finger2_joint4: -0.17755
    finger3_joint1: 0.60000
    finger3_joint2: 0.00000
    finger3_joint3: 0.60000
    finger3_joint4: 0.50000
    finger4_joint1: 0.60000
    finger4_joint2: 0.00000
    finger4_joint3: 0.60000
    finger4_joint4: 0.50000
    finger5_joint1: 0.60000
    finger5_joint2: 0.00000
    finger5_joint3: 0.60000
    finger5_joint4: 0.50000

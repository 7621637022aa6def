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
pregrasp:   # near pinching the cylinder with fingers 1 and 2 (distances 11.3, 18.4 mm)
  palm_in_object:   # palm pose in the cylinder frame (centre, z up)
    xyz: [-0.066692, 0.053416, 0.124863]
    rpy: [3.097614, -0.101158, 0.000580]
  joints:
    finger1_joint1: 0.39320
    finger1_joint2: 0.05217
    finger1_joint3: -0.01634
    finger1_joint4: 1.07033
    finger2_joint1: 0.97995
    finger2_joint2: -0.17838
    finger2_joint3: 0.94324
    finger2_joint4: 0.72618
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

# Franka Emika Panda (7 joints), from shared/data/real/panda_gaz2019/README.md:
# Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, RA-L 4(4) 2019, supplementary material
# (modified DH, "feasible" inertial parameters Tables VIII-IX, friction Table I).
# Units are in the key names; the loader converts to SI. Schema: forcefreed --help-config.
#
# Joint limits and speeds: public Franka datasheet values in rad and rad/s, written here in
# degrees (exact conversions, 17 significant digits; the rad values are in the comments).
# The Panda measures link-side joint torques: efforts are in Nm, and the drive block is a
# placeholder with kt_joint_Nm_per_A 1.0 so that "current" reads as joint torque in Nm
# (rated = peak = the datasheet torque limit); encoder resolution, gear ratio and node ids
# are placeholders too (the arm is driven through libfranka, not CANopen).
# Friction: no eq. (9) table. The published offset sigmoid
#   phi1/(1+exp(-phi2 (v+phi3))) - phi1/(1+exp(-phi2 phi3))
#     = (phi1/2) [tanh(phi2 (v+phi3)/2) - tanh(phi2 phi3/2)]
# is exactly the catalogue's coulomb effect with fc_Nm = phi1/2, b_s_per_rad = phi2,
# v_offset_rad_s = phi3.

robot:
  name: franka-panda
  gravity_m_s2: [0, 0, -9.81]   # table-mounted upright (README: assumption, consistent with the static check)

joints:
  - name: panda_joint1
    dh: {alpha_deg: 0, a_m: 0, d_m: 0.333, theta_offset_deg: 0, direction: 1}
    limits: {pos_min_deg: -166.00306198325342, pos_max_deg: 166.00306198325342,   # -2.8973 .. 2.8973 rad
             speed_max_deg_s: 124.61832044095404}   # 2.175 rad/s
    drive: {node_id: 1, kt_joint_Nm_per_A: 1.0, rated_current_A: 87, peak_current_A: 87,   # torque sensing: "A" = Nm
            encoder_counts_per_rev: 1048576, gear_ratio: 1, polarity: 1}
    link:   # c_z not identifiable ("*" in the supplement): 0
      mass_kg: 4.970684
      com_m: [3.875e-03, 2.081e-03, 0]
      inertia_kg_m2: {xx: 7.0337e-01, yy: 7.0661e-01, zz: 9.1170e-03, xy: -1.3900e-04, xz: 6.7720e-03, yz: 1.9169e-02}
    friction:
      effort_unit: Nm
      velocity_unit: rad_s
      effects:   # phi1 = 5.4615e-01 Nm, phi2 = 5.1181e+00 s/rad, phi3 = 3.9533e-02 rad/s
        - {effect: coulomb, fc_Nm: 0.273075, b_s_per_rad: 5.1181e+00, v_offset_rad_s: 3.9533e-02}
    compensation: {static_friction: sigmoid, sigmoid_b_s_per_rad: 5.1181e+00}

  - name: panda_joint2
    dh: {alpha_deg: -90, a_m: 0, d_m: 0, theta_offset_deg: 0, direction: 1}
    limits: {pos_min_deg: -101.00100012566152, pos_max_deg: 101.00100012566152,   # -1.7628 .. 1.7628 rad
             speed_max_deg_s: 124.61832044095404}   # 2.175 rad/s
    drive: {node_id: 2, kt_joint_Nm_per_A: 1.0, rated_current_A: 87, peak_current_A: 87,   # torque sensing: "A" = Nm
            encoder_counts_per_rev: 1048576, gear_ratio: 1, polarity: 1}
    link:
      mass_kg: 0.646926
      com_m: [-3.141e-03, -2.872e-02, 3.495e-03]
      inertia_kg_m2: {xx: 7.9620e-03, yy: 2.8110e-02, zz: 2.5995e-02, xy: -3.9250e-03, xz: 1.0254e-02, yz: 7.0400e-04}
    friction:
      effort_unit: Nm
      velocity_unit: rad_s
      effects:   # phi1 = 0.87224 Nm, phi2 = 9.0657e+00 s/rad, phi3 = 2.5882e-02 rad/s
        - {effect: coulomb, fc_Nm: 0.43612, b_s_per_rad: 9.0657e+00, v_offset_rad_s: 2.5882e-02}
    compensation: {static_friction: sigmoid, sigmoid_b_s_per_rad: 9.0657e+00}

  - name: panda_joint3
    dh: {alpha_deg: 90, a_m: 0, d_m: 0.316, theta_offset_deg: 0, direction: 1}
    limits: {pos_min_deg: -166.00306198325342, pos_max_deg: 166.00306198325342,   # -2.8973 .. 2.8973 rad
             speed_max_deg_s: 124.61832044095404}   # 2.175 rad/s
    drive: {node_id: 3, kt_joint_Nm_per_A: 1.0, rated_current_A: 87, peak_current_A: 87,   # torque sensing: "A" = Nm
            encoder_counts_per_rev: 1048576, gear_ratio: 1, polarity: 1}
    link:
      mass_kg: 3.228604
      com_m: [2.7518e-02, 3.9252e-02, -6.6502e-02]
      inertia_kg_m2: {xx: 3.7242e-02, yy: 3.6155e-02, zz: 1.0830e-02, xy: -4.7610e-03, xz: -1.1396e-02, yz: -1.2805e-02}
    friction:
      effort_unit: Nm
      velocity_unit: rad_s
      effects:   # phi1 = 6.4068e-01 Nm, phi2 = 1.0136e+01 s/rad, phi3 = -4.6070e-02 rad/s
        - {effect: coulomb, fc_Nm: 0.32034, b_s_per_rad: 1.0136e+01, v_offset_rad_s: -4.6070e-02}
    compensation: {static_friction: sigmoid, sigmoid_b_s_per_rad: 1.0136e+01}

  - name: panda_joint4
    dh: {alpha_deg: 90, a_m: 0.0825, d_m: 0, theta_offset_deg: 0, direction: 1}
    limits: {pos_min_deg: -176.00117550828628, pos_max_deg: -3.9992454100131463,   # -3.0718 .. -0.0698 rad
             speed_max_deg_s: 124.61832044095404}   # 2.175 rad/s
    drive: {node_id: 4, kt_joint_Nm_per_A: 1.0, rated_current_A: 87, peak_current_A: 87,   # torque sensing: "A" = Nm
            encoder_counts_per_rev: 1048576, gear_ratio: 1, polarity: 1}
    link:
      mass_kg: 3.587895
      com_m: [-5.317e-02, 1.04419e-01, 2.7454e-02]
      inertia_kg_m2: {xx: 2.5853e-02, yy: 1.9552e-02, zz: 2.8323e-02, xy: 7.7960e-03, xz: -1.3320e-03, yz: 8.6410e-03}
    friction:
      effort_unit: Nm
      velocity_unit: rad_s
      effects:   # phi1 = 1.2794e+00 Nm, phi2 = 5.5903e+00 s/rad, phi3 = 3.6194e-02 rad/s
        - {effect: coulomb, fc_Nm: 0.6397, b_s_per_rad: 5.5903e+00, v_offset_rad_s: 3.6194e-02}
    compensation: {static_friction: sigmoid, sigmoid_b_s_per_rad: 5.5903e+00}

  - name: panda_joint5
    dh: {alpha_deg: -90, a_m: -0.0825, d_m: 0.384, theta_offset_deg: 0, direction: 1}
    limits: {pos_min_deg: -166.00306198325342, pos_max_deg: 166.00306198325342,   # -2.8973 .. 2.8973 rad
             speed_max_deg_s: 149.54198452914486}   # 2.61 rad/s
    drive: {node_id: 5, kt_joint_Nm_per_A: 1.0, rated_current_A: 12, peak_current_A: 12,   # torque sensing: "A" = Nm
            encoder_counts_per_rev: 1048576, gear_ratio: 1, polarity: 1}
    link:
      mass_kg: 1.225946
      com_m: [-1.1953e-02, 4.1065e-02, -3.8437e-02]
      inertia_kg_m2: {xx: 3.5549e-02, yy: 2.9474e-02, zz: 8.6270e-03, xy: -2.1170e-03, xz: -4.0370e-03, yz: 2.2900e-04}
    friction:
      effort_unit: Nm
      velocity_unit: rad_s
      effects:   # phi1 = 8.3904e-01 Nm, phi2 = 8.3469e+00 s/rad, phi3 = 2.6226e-02 rad/s
        - {effect: coulomb, fc_Nm: 0.41952, b_s_per_rad: 8.3469e+00, v_offset_rad_s: 2.6226e-02}
    compensation: {static_friction: sigmoid, sigmoid_b_s_per_rad: 8.3469e+00}

  - name: panda_joint6
    dh: {alpha_deg: 90, a_m: 0, d_m: 0, theta_offset_deg: 0, direction: 1}
    limits: {pos_min_deg: -1.0026761414789407, pos_max_deg: 215.0024126228414,   # -0.0175 .. 3.7525 rad
             speed_max_deg_s: 149.54198452914486}   # 2.61 rad/s
    drive: {node_id: 6, kt_joint_Nm_per_A: 1.0, rated_current_A: 12, peak_current_A: 12,   # torque sensing: "A" = Nm
            encoder_counts_per_rev: 1048576, gear_ratio: 1, polarity: 1}
    link:
      mass_kg: 1.666555
      com_m: [6.0149e-02, -1.4117e-02, -1.0517e-02]
      inertia_kg_m2: {xx: 1.9640e-03, yy: 4.3540e-03, zz: 5.4330e-03, xy: 1.0900e-04, xz: -1.1580e-03, yz: 3.4100e-04}
    friction:
      effort_unit: Nm
      velocity_unit: rad_s
      effects:   # phi1 = 3.0301e-01 Nm, phi2 = 1.7133e+01 s/rad, phi3 = -2.1047e-02 rad/s
        - {effect: coulomb, fc_Nm: 0.151505, b_s_per_rad: 1.7133e+01, v_offset_rad_s: -2.1047e-02}
    compensation: {static_friction: sigmoid, sigmoid_b_s_per_rad: 1.7133e+01}

  - name: panda_joint7
    dh: {alpha_deg: 90, a_m: 0.088, d_m: 0, theta_offset_deg: 0, direction: 1}
    limits: {pos_min_deg: -166.00306198325342, pos_max_deg: 166.00306198325342,   # -2.8973 .. 2.8973 rad
             speed_max_deg_s: 149.54198452914486}   # 2.61 rad/s
    drive: {node_id: 7, kt_joint_Nm_per_A: 1.0, rated_current_A: 12, peak_current_A: 12,   # torque sensing: "A" = Nm
            encoder_counts_per_rev: 1048576, gear_ratio: 1, polarity: 1}
    link:
      mass_kg: 0.735522
      com_m: [1.0517e-02, -4.252e-03, 6.1597e-02]
      inertia_kg_m2: {xx: 1.2516e-02, yy: 1.0027e-02, zz: 4.8150e-03, xy: -4.2800e-04, xz: -1.1960e-03, yz: -7.4100e-04}
    friction:
      effort_unit: Nm
      velocity_unit: rad_s
      effects:   # phi1 = 5.6489e-01 Nm, phi2 = 1.0336e+01 s/rad, phi3 = 3.5526e-03 rad/s
        - {effect: coulomb, fc_Nm: 0.282445, b_s_per_rad: 1.0336e+01, v_offset_rad_s: 3.5526e-03}
    compensation: {static_friction: sigmoid, sigmoid_b_s_per_rad: 1.0336e+01}

flange: {xyz_m: [0, 0, 0.107], rpy_deg: [0, 0, 0]}   # README: flange d = 0.107 m (fixed)
tcp: {xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}          # no hand: the published parameters exclude it

compensation:
  k: 0.9

# The arm of paper 000 (current-based direct teaching): 6 rotational joints, 6 kg payload,
# 1400 mm reach, no force/torque or joint temperature sensors (paper 000 II).
# Units are in the key names; the loader converts to SI. Schema: forcefreed --help-config.
#
# From the paper, exactly as printed: DH (Table III), limits and speeds (Table I), torque
# constants (Table II), friction (Table IV), k = 0.9 (III.B), static-friction method per
# joint (III.C: the paper used sigmoid for J2, J3, J5 and dither for J1, J4, J6; this file
# ships dither on every joint, see "compensation" below).
# ESTIMATES, not from the paper (replace with the manufacturer's CAD data, which the paper
# used but did not print): link masses, centres of mass, inertias; rated/peak currents;
# encoder resolution; gear ratios; drive polarity; flange offset; rotor inertias.
#
# Rotor inertias (motor side, rotor + brake + gear input; docs/physics.md "Armature"): servo
# motors of the sizes such an arm uses, 750 W-1 kW on J1/J2 (2.0e-4 kg m^2), 400 W on J3
# (0.8e-4), 100-200 W on the wrist (0.25e-4, 0.12e-4). Reflected through the gear ratios the
# joints feel 2.9, 2.9, 0.82, 0.063, 0.063, 0.030 kg m^2: on the wrist far more than the
# links themselves (J6's link: 0.0006 kg m^2).
#
# Inertial estimates: boxes/cylinders of plausible size for a ~150 kg arm (84.5 kg moving
# links), COMs inside the links, consistent with a2 = 0.59 m and d4 = 0.625 m. Expected
# gravity torque: J2 about 300 Nm with the arm stretched horizontally, J3 about 70 Nm
# (next to Table V's Coulomb 117 / 41 Nm). Every peak current gives Kt * peak well above
# gravity + Coulomb friction.
#
# Friction (Table IV, eq. 9) is read as motor current in A over joint speed in deg/s: the
# paper calls the unit "current permillage", but only amperes match Table V where they can
# be compared: J1 0.821 A x 76 Nm/A = 62 Nm vs 61 Nm, J4 0.1109 A x 20 Nm/A = 2.2 vs 2.4 Nm
# (J2 66 vs 117, J3 28 vs 41, J5 2.9 vs 4.2, J6 1.5 vs 1.0 do not agree under any reading).
# Another reading is a change of effort_unit/velocity_unit only.
# The one set per joint was measured after a 20-minute warm-up (II.D); the temperature was
# not printed: temperature_C 40 is an ASSUMPTION, and with no joint sensor (source: none)
# the controller uses fixed_C 40 so that this set applies.

robot:
  name: industrial-6kg-1400mm
  gravity_m_s2: [0, 0, -9.81]   # floor mounted, base z up

joints:
  - name: J1
    # Table III: alpha 0, a 0, d 0.415, theta = -pos1
    dh: {alpha_deg: 0, a_m: 0, d_m: 0.415, theta_offset_deg: 0, direction: -1}
    limits: {pos_min_deg: -165, pos_max_deg: 165, speed_max_deg_s: 180}    # Table I
    drive: {node_id: 1, kt_joint_Nm_per_A: 76, rated_current_A: 3.0, peak_current_A: 9.0,   # Kt: Table II
            encoder_counts_per_rev: 1048576, gear_ratio: 121, polarity: 1,
            rotor_inertia_kg_m2: 2.0e-4}
    temperature: {source: none, fixed_C: 40}
    link:   # turret: box 0.40 x 0.35 x 0.45 m (estimate)
      mass_kg: 35.0
      com_m: [0.06, 0.0, -0.10]
      inertia_kg_m2: {xx: 0.948, yy: 1.057, zz: 0.824, xy: 0, xz: 0, yz: 0}
    friction:
      effort_unit: A
      velocity_unit: deg_s
      interpolation: linear
      sets:
        - {temperature_C: 40, fc: 0.8210, fv: 1.966e-3, fb: 7.438e-6, ft: -1.824e-8}   # Table IV J1
    # dither 40 ms on the heavy joints: a joint that breaks free must pass the blend speed
    # (0.05 deg/s) within one half period to keep sliding (docs/teaching.md section 4).
    compensation: {static_friction: dither, dither_amplitude_ratio: 1.0, dither_period_ms: 40,
                   dither_speed_threshold_deg_s: 0.05, limit_zone_deg: 10, teach_speed_limit_deg_s: 30,
                   friction_uncertainty: 0.15, wall_zone_deg: 3}

  - name: J2
    # Table III: alpha 90, a 0.18, d 0, theta = 90 - pos2
    dh: {alpha_deg: 90, a_m: 0.18, d_m: 0, theta_offset_deg: 90, direction: -1}
    limits: {pos_min_deg: -90, pos_max_deg: 155, speed_max_deg_s: 180}     # Table I
    drive: {node_id: 2, kt_joint_Nm_per_A: 76, rated_current_A: 4.0, peak_current_A: 12.0,  # Kt: Table II
            encoder_counts_per_rev: 1048576, gear_ratio: 121, polarity: 1,
            rotor_inertia_kg_m2: 2.0e-4}
    temperature: {source: none, fixed_C: 40}
    link:   # upper arm along x2 to the elbow (a2 = 0.59): box 0.70 x 0.16 x 0.20 m (estimate)
      mass_kg: 18.0
      com_m: [0.295, 0.0, 0.0]
      inertia_kg_m2: {xx: 0.0984, yy: 0.795, zz: 0.7734, xy: 0, xz: 0, yz: 0}
    friction:
      effort_unit: A
      velocity_unit: deg_s
      interpolation: linear
      sets:
        - {temperature_C: 40, fc: 0.8733, fv: 8.08e-4, fb: 2.33e-5, ft: 9.477e-8}     # Table IV J2
    # dither 40 ms on the heavy joints: a joint that breaks free must pass the blend speed
    # (0.05 deg/s) within one half period to keep sliding (docs/teaching.md section 4).
    compensation: {static_friction: dither, dither_amplitude_ratio: 1.0, dither_period_ms: 40,
                   dither_speed_threshold_deg_s: 0.05, limit_zone_deg: 10, teach_speed_limit_deg_s: 30,
                   friction_uncertainty: 0.15, wall_zone_deg: 3}

  - name: J3
    # Table III: alpha 0, a 0.59, d 0, theta = -pos3
    dh: {alpha_deg: 0, a_m: 0.59, d_m: 0, theta_offset_deg: 0, direction: -1}
    limits: {pos_min_deg: -200, pos_max_deg: 70, speed_max_deg_s: 200}     # Table I
    drive: {node_id: 3, kt_joint_Nm_per_A: 56, rated_current_A: 3.0, peak_current_A: 9.0,   # Kt: Table II
            encoder_counts_per_rev: 1048576, gear_ratio: 101, polarity: 1,
            rotor_inertia_kg_m2: 0.8e-4}
    temperature: {source: none, fixed_C: 40}
    link:   # elbow housing with the J4 motor: box 0.30 x 0.35 x 0.25 m (estimate)
      mass_kg: 20.0
      com_m: [0.09, -0.06, 0.0]
      inertia_kg_m2: {xx: 0.3083, yy: 0.2542, zz: 0.3542, xy: 0, xz: 0, yz: 0}
    friction:
      effort_unit: A
      velocity_unit: deg_s
      interpolation: linear
      sets:
        - {temperature_C: 40, fc: 0.5092, fv: 3.910e-3, fb: 1.2064e-6, ft: -4.337e-8}  # Table IV J3
    # dither 40 ms on the heavy joints: a joint that breaks free must pass the blend speed
    # (0.05 deg/s) within one half period to keep sliding (docs/teaching.md section 4).
    compensation: {static_friction: dither, dither_amplitude_ratio: 1.0, dither_period_ms: 40,
                   dither_speed_threshold_deg_s: 0.05, limit_zone_deg: 10, teach_speed_limit_deg_s: 30,
                   friction_uncertainty: 0.15, wall_zone_deg: 3}

  - name: J4
    # Table III: alpha 90, a 0.125, d 0.625, theta = -pos4
    dh: {alpha_deg: 90, a_m: 0.125, d_m: 0.625, theta_offset_deg: 0, direction: -1}
    limits: {pos_min_deg: -170, pos_max_deg: 170, speed_max_deg_s: 450}    # Table I
    drive: {node_id: 4, kt_joint_Nm_per_A: 20, rated_current_A: 1.5, peak_current_A: 4.5,   # Kt: Table II
            encoder_counts_per_rev: 1048576, gear_ratio: 50, polarity: 1,
            rotor_inertia_kg_m2: 0.25e-4}
    temperature: {source: none, fixed_C: 40}
    link:   # forearm tube along z4 behind the wrist: cylinder r 0.07 m, length 0.5 m (estimate)
      mass_kg: 8.0
      com_m: [0.0, 0.0, -0.30]
      inertia_kg_m2: {xx: 0.1765, yy: 0.1765, zz: 0.0196, xy: 0, xz: 0, yz: 0}
    friction:
      effort_unit: A
      velocity_unit: deg_s
      interpolation: linear
      sets:
        - {temperature_C: 40, fc: 0.1109, fv: 6.51e-4, fb: -1.397e-6, ft: 2.13e-9}    # Table IV J4
    compensation: {static_friction: dither, dither_amplitude_ratio: 1.0, dither_period_ms: 20,
                   dither_speed_threshold_deg_s: 0.05, limit_zone_deg: 10, teach_speed_limit_deg_s: 30,
                   friction_uncertainty: 0.15, wall_zone_deg: 3}

  - name: J5
    # Table III: alpha -90, a 0, d 0, theta = -pos5
    dh: {alpha_deg: -90, a_m: 0, d_m: 0, theta_offset_deg: 0, direction: -1}
    limits: {pos_min_deg: -120, pos_max_deg: 120, speed_max_deg_s: 320}    # Table I
    drive: {node_id: 5, kt_joint_Nm_per_A: 22, rated_current_A: 1.5, peak_current_A: 4.5,   # Kt: Table II
            encoder_counts_per_rev: 1048576, gear_ratio: 50, polarity: 1,
            rotor_inertia_kg_m2: 0.25e-4}
    temperature: {source: none, fixed_C: 40}
    link:   # wrist housing: box 0.12 x 0.15 x 0.12 m, COM towards the flange (-y5) (estimate)
      mass_kg: 3.0
      com_m: [0.0, -0.04, 0.0]
      inertia_kg_m2: {xx: 0.00923, yy: 0.0072, zz: 0.00923, xy: 0, xz: 0, yz: 0}
    friction:
      effort_unit: A
      velocity_unit: deg_s
      interpolation: linear
      sets:
        - {temperature_C: 40, fc: 0.1333, fv: 2.280e-3, fb: -8.39e-6, ft: 1.461e-8}   # Table IV J5
    compensation: {static_friction: dither, dither_amplitude_ratio: 1.0, dither_period_ms: 20,
                   dither_speed_threshold_deg_s: 0.05, limit_zone_deg: 10, teach_speed_limit_deg_s: 30,
                   friction_uncertainty: 0.15, wall_zone_deg: 3}

  - name: J6
    # Table III: alpha 90, a 0, d 0, theta = -pos6
    dh: {alpha_deg: 90, a_m: 0, d_m: 0, theta_offset_deg: 0, direction: -1}
    limits: {pos_min_deg: -360, pos_max_deg: 360, speed_max_deg_s: 450}    # Table I
    drive: {node_id: 6, kt_joint_Nm_per_A: 15, rated_current_A: 1.0, peak_current_A: 3.0,   # Kt: Table II
            encoder_counts_per_rev: 1048576, gear_ratio: 50, polarity: 1,
            rotor_inertia_kg_m2: 0.12e-4}
    temperature: {source: none, fixed_C: 40}
    link:   # flange disk: cylinder r 0.05 m, 0.03 m thick, along z6 (estimate)
      mass_kg: 0.5
      com_m: [0.0, 0.0, 0.08]
      inertia_kg_m2: {xx: 0.00035, yy: 0.00035, zz: 0.000625, xy: 0, xz: 0, yz: 0}
    friction:
      effort_unit: A
      velocity_unit: deg_s
      interpolation: linear
      sets:
        - {temperature_C: 40, fc: 0.0991, fv: 1.46e-4, fb: 2.112e-7, ft: -5.47e-10}   # Table IV J6
    compensation: {static_friction: dither, dither_amplitude_ratio: 1.0, dither_period_ms: 20,
                   dither_speed_threshold_deg_s: 0.05, limit_zone_deg: 10, teach_speed_limit_deg_s: 30,
                   friction_uncertainty: 0.15, wall_zone_deg: 3}

flange: {xyz_m: [0, 0, 0.1], rpy_deg: [0, 0, 0]}   # J6 frame -> flange (estimate; d6 = 0 in Table III)
tcp: {xyz_m: [0, 0, 0], rpy_deg: [0, 0, 0]}        # no tool
payload: {mass_kg: 0, com_m: [0, 0, 0]}            # up to 6 kg (II); none configured

# Teaching law (model/compensation.hpp, docs/teaching.md). Per joint above:
#  - static_friction dither on EVERY joint: the breakaway assist. The sigmoid of eq. (8) is
#    zero at rest, so J2, J3, J5 got no help until they slid (drag ratio 1.0, then a lurch).
#    The dither amplitude is capped by the guarantee at c fc (c below), under the lowest
#    static friction the joint can have, so it never moves a joint alone.
#  - friction_uncertainty 0.15: the true friction may be 15 % off the model either way
#    (temperature, Fig. 6; wear; load). Every friction compensation is capped at
#    c = (1 - passivity_margin)(1 - 0.15) = 0.829 of the model, whatever k is set.
#  - wall_zone_deg 3: a spring-damper wall over the last 3 deg before each soft limit.
compensation:
  k: 0.9                          # III.B, eq. (10)-(11); capped at c by the guarantee
  velocity_fade_start_ratio: 0.8  # III.E: viscous compensation fades to 0 at the speed limit
  tcp_speed_limit_mm_s: 250       # ISO 10218-1 hand guiding (beyond the paper)
  tcp_damping_N_s_per_m: 200
  torque_rate_limit_Nm_s: 1000
  lowpass_cutoff_Hz: 100
  passivity_margin: 0.025         # eps: at -15 % friction 2.5 % of it is left to stop a joint
  release_stop_time_ms: 400       # released at 30 deg/s: stopped within 0.4 s (target 0.5 s)
  overspeed_time_constant_ms: 20  # over-speed damping = M_jj / 20 ms (capped for stability)
  wall_force_ratio: 3             # wall torque at the soft limit: 3 x the largest true fc
  wall_damping_ratio: 1           # critically damped wall

# Realistic model mismatch: the controller's model is the paper's arm, the truth differs by
# true friction +-10 % per joint (friction_scale 0.9..1.1), a Stribeck effect on J1, J4, J6
# (delta_fs 30 % of the Coulomb torque fc x Kt: J1 0.821 A x 76 = 62 Nm -> 19 Nm, J4 2.2 Nm ->
# 0.67 Nm, J6 1.5 Nm -> 0.45 Nm) and 2 % more link mass (mass_scale 1.02).
# Sensors as demo.yaml (current noise 1 sigma in joint torque: J1 1.1, J2 1.5, J3 0.84,
# J4 0.15, J5 0.17, J6 0.075 Nm).
robot_file: ../robots/industrial-6kg-1400mm.yaml

truth:
  seed: 1
  substeps: 4
  ambient_C: 40
  initial_temperature_C: 40
  mass_scale: 1.02
  drive: {watchdog_timeout_ms: 10, heartbeat_period_ms: 100}
  joints:
    - name: J1
      current_noise_A: 0.015
      current_quantum_A: 2.75e-4
      velocity_noise_rad_s: 1.0e-4
      friction_scale: 1.08
      effects: [{effect: stribeck, delta_fs_Nm: 18.7, vs_rad_s: 0.03}]
    - name: J2
      current_noise_A: 0.020
      current_quantum_A: 3.66e-4
      velocity_noise_rad_s: 1.0e-4
      friction_scale: 0.93
    - name: J3
      current_noise_A: 0.015
      current_quantum_A: 2.75e-4
      velocity_noise_rad_s: 1.0e-4
      friction_scale: 1.10
    - name: J4
      current_noise_A: 0.0075
      current_quantum_A: 1.37e-4
      velocity_noise_rad_s: 1.0e-4
      friction_scale: 0.90
      effects: [{effect: stribeck, delta_fs_Nm: 0.67, vs_rad_s: 0.04}]
    - name: J5
      current_noise_A: 0.0075
      current_quantum_A: 1.37e-4
      velocity_noise_rad_s: 1.0e-4
      friction_scale: 1.05
    - name: J6
      current_noise_A: 0.005
      current_quantum_A: 9.2e-5
      velocity_noise_rad_s: 1.0e-4
      friction_scale: 0.95
      effects: [{effect: stribeck, delta_fs_Nm: 0.45, vs_rad_s: 0.05}]

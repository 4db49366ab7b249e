# Hidden effect: Stribeck on J1 and J4, with exponent 1 (not the candidate's default 2).
# J1 delta_fs 18 Nm (16x noise), J4 0.8 Nm (5x noise); vs 0.03 rad/s.
# Sensors as demo.yaml (current noise 1 sigma in joint torque: J1 1.1, J2 1.5, J3 0.84,
# J4 0.15, J5 0.17, J6 0.075 Nm).
robot_file: ../robots/industrial-6kg-1400mm.yaml

truth:
  seed: 1
  substeps: 4
  ambient_C: 40
  initial_temperature_C: 40
  drive: {watchdog_timeout_ms: 10, heartbeat_period_ms: 100}
  joints:
    - name: J1
      current_noise_A: 0.015
      current_quantum_A: 2.75e-4
      velocity_noise_rad_s: 1.0e-4
      effects: [{effect: stribeck, delta_fs_Nm: 18.0, vs_rad_s: 0.03, exponent: 1.0}]
    - {name: J2, current_noise_A: 0.020, current_quantum_A: 3.66e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J3, current_noise_A: 0.015, current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - name: J4
      current_noise_A: 0.0075
      current_quantum_A: 1.37e-4
      velocity_noise_rad_s: 1.0e-4
      effects: [{effect: stribeck, delta_fs_Nm: 0.8, vs_rad_s: 0.03, exponent: 1.0}]
    - {name: J5, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J6, current_noise_A: 0.005, current_quantum_A: 9.2e-5, velocity_noise_rad_s: 1.0e-4}

# Hidden effect: the true torque constant of J2 is 8 % above the configured 76 Nm/A
# (kt_ratio 1.08): holding 300 Nm of gravity draws 0.29 A less than predicted (15x noise).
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
    - {name: J1, current_noise_A: 0.015, current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - name: J2
      current_noise_A: 0.020
      current_quantum_A: 3.66e-4
      velocity_noise_rad_s: 1.0e-4
      kt_ratio: 1.08
    - {name: J3, current_noise_A: 0.015, current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J4, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J5, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J6, current_noise_A: 0.005, current_quantum_A: 9.2e-5, velocity_noise_rad_s: 1.0e-4}

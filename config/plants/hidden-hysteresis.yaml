# Hidden effect: pre-sliding hysteresis on J4 and J6, as LuGre (truth only; the model lab's
# candidate is Dahl, the other form). Extra friction with bristle dynamics on top of the table:
# J4 fc 0.6 / fs 0.8 Nm (4-5x noise), J6 fc 0.3 / fs 0.4 Nm (4-5x noise); pre-sliding
# displacement fc / sigma0 of about 1 mrad.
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
    - {name: J2, current_noise_A: 0.020, current_quantum_A: 3.66e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J3, current_noise_A: 0.015, current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - name: J4
      current_noise_A: 0.0075
      current_quantum_A: 1.37e-4
      velocity_noise_rad_s: 1.0e-4
      effects: [{effect: lugre, sigma0_Nm_per_rad: 600, sigma1_Nm_s_per_rad: 0.5, fc_Nm: 0.6,
                 fs_Nm: 0.8, vs_rad_s: 0.03}]
    - {name: J5, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - name: J6
      current_noise_A: 0.005
      current_quantum_A: 9.2e-5
      velocity_noise_rad_s: 1.0e-4
      effects: [{effect: lugre, sigma0_Nm_per_rad: 300, sigma1_Nm_s_per_rad: 0.2, fc_Nm: 0.3,
                 fs_Nm: 0.4, vs_rad_s: 0.03}]

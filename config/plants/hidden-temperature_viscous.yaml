# Hidden effect: temperature-dependent viscous friction on J3 and J5. The arm runs cold
# (ambient and start 20 degC) while the table was measured at 40 degC: the true viscous slope
# is higher by -dfv_dT x 20 K: J3 +4 Nm s/rad (+32 %; 4 Nm at 1 rad/s = 5x noise),
# J5 +1 Nm s/rad (+35 %; 6x noise at 1 rad/s).
# Sensors as demo.yaml (current noise 1 sigma in joint torque: J1 1.1, J2 1.5, J3 0.84,
# J4 0.15, J5 0.17, J6 0.075 Nm).
robot_file: ../robots/industrial-6kg-1400mm.yaml

truth:
  seed: 1
  substeps: 4
  ambient_C: 20
  initial_temperature_C: 20
  drive: {watchdog_timeout_ms: 10, heartbeat_period_ms: 100}
  joints:
    - {name: J1, current_noise_A: 0.015, current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J2, current_noise_A: 0.020, current_quantum_A: 3.66e-4, velocity_noise_rad_s: 1.0e-4}
    - name: J3
      current_noise_A: 0.015
      current_quantum_A: 2.75e-4
      velocity_noise_rad_s: 1.0e-4
      effects: [{effect: temperature_viscous, dfv_dT_Nm_s_per_rad_K: -0.2, reference_C: 40}]
    - {name: J4, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - name: J5
      current_noise_A: 0.0075
      current_quantum_A: 1.37e-4
      velocity_noise_rad_s: 1.0e-4
      effects: [{effect: temperature_viscous, dfv_dT_Nm_s_per_rad_K: -0.05, reference_C: 40}]
    - {name: J6, current_noise_A: 0.005, current_quantum_A: 9.2e-5, velocity_noise_rad_s: 1.0e-4}

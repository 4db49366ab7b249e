# Hidden effect: position ripple (transmission error, once and twice per motor turn) on J1
# and J4. J1: period 2 pi / 121 rad, 6 Nm + 3 Nm (5x and 2.6x noise); J4: period 2 pi / 50 rad,
# 0.6 Nm + 0.3 Nm (4x and 2x noise).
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
      effects: [{effect: position_ripple, period_rad: 0.0519270, a1_Nm: 6.0, b2_Nm: 3.0}]
    - {name: J2, current_noise_A: 0.020, current_quantum_A: 3.66e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J3, current_noise_A: 0.015, current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - name: J4
      current_noise_A: 0.0075
      current_quantum_A: 1.37e-4
      velocity_noise_rad_s: 1.0e-4
      effects: [{effect: position_ripple, period_rad: 0.1256637, a1_Nm: 0.6, b2_Nm: 0.3}]
    - {name: J5, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J6, current_noise_A: 0.005, current_quantum_A: 9.2e-5, velocity_noise_rad_s: 1.0e-4}

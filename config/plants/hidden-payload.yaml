# Hidden effect: a 4 kg tool at the flange the model does not know (truth.payload; the model
# has none): COM 0.05 m out along the flange z axis. Mostly J2, J3, J5: about 47 Nm gravity on
# J2 with the arm stretched (30x noise), 25 Nm on J3, 2 Nm on J5.
# Sensors as demo.yaml (current noise 1 sigma in joint torque: J1 1.1, J2 1.5, J3 0.84,
# J4 0.15, J5 0.17, J6 0.075 Nm).
robot_file: ../robots/industrial-6kg-1400mm.yaml

truth:
  seed: 1
  substeps: 4
  ambient_C: 40
  initial_temperature_C: 40
  payload: {mass_kg: 4.0, com_m: [0, 0, 0.05], inertia_kg_m2: {xx: 0.006, yy: 0.006, zz: 0.005}}
  drive: {watchdog_timeout_ms: 10, heartbeat_period_ms: 100}
  joints:
    - {name: J1, current_noise_A: 0.015, current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J2, current_noise_A: 0.020, current_quantum_A: 3.66e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J3, current_noise_A: 0.015, current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J4, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J5, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J6, current_noise_A: 0.005, current_quantum_A: 9.2e-5, velocity_noise_rad_s: 1.0e-4}

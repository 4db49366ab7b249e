# ffsim's plant for the demo: the paper's arm (robots/industrial-6kg-1400mm.yaml) is both the
# model and the truth, with modest realistic sensors and no hidden effects. Schema: the robot
# file's, plus truth: (config/README.md, "Plant files").
# Sensors: current noise 0.5 % of the rated current, current quantum 2 x peak / 65536 (16 bit
# over +-peak), encoder from the drive data (auto: 2 pi / (counts x gear)), current loop 1 kHz.
# Temperature 40 degC, the friction table's.
robot_file: ../robots/industrial-6kg-1400mm.yaml

truth:
  seed: 1
  substeps: 4
  ambient_C: 40
  initial_temperature_C: 40
  # The demo runs on shared machines without PREEMPT_RT, where the daemon can stall for tens
  # of ms; a cabinet keeps the 10 ms default.
  drive: {watchdog_timeout_ms: 150, heartbeat_period_ms: 100}
  joints:
    - {name: J1, current_noise_A: 0.015,  current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J2, current_noise_A: 0.020,  current_quantum_A: 3.66e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J3, current_noise_A: 0.015,  current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J4, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J5, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J6, current_noise_A: 0.005,  current_quantum_A: 9.2e-5,  velocity_noise_rad_s: 1.0e-4}

# ffsim's plant for the demo's model-lab loop (scripts/demo): the paper's arm
# (robots/industrial-6kg-1400mm.yaml) with a hidden effect the robot file lacks: a 4 kg tool
# at the flange that nobody configured (truth.payload; the robot file says payload 0). COM
# 0.05 m out along the flange z axis: about 47 Nm of gravity on J2 with the arm stretched
# (30x the current noise), 25 Nm on J3, 2 Nm on J5. In teach the uncompensated weight pulls
# the arm down; the model lab finds it (diagnose: payload), fits it (add) and the daemon
# reloads the fitted file. Sensors and drive timing as demo.yaml (shared machines without
# PREEMPT_RT: watchdog 150 ms).
robot_file: ../robots/industrial-6kg-1400mm.yaml

truth:
  seed: 1
  substeps: 4
  ambient_C: 40
  initial_temperature_C: 40
  payload: {mass_kg: 4.0, com_m: [0, 0, 0.05], inertia_kg_m2: {xx: 0.006, yy: 0.006, zz: 0.005}}
  drive: {watchdog_timeout_ms: 150, heartbeat_period_ms: 100}
  joints:
    - {name: J1, current_noise_A: 0.015,  current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J2, current_noise_A: 0.020,  current_quantum_A: 3.66e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J3, current_noise_A: 0.015,  current_quantum_A: 2.75e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J4, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J5, current_noise_A: 0.0075, current_quantum_A: 1.37e-4, velocity_noise_rad_s: 1.0e-4}
    - {name: J6, current_noise_A: 0.005,  current_quantum_A: 9.2e-5,  velocity_noise_rad_s: 1.0e-4}

# Tests of the model lab core (tools/ffmodel/lab). realdata: reads shared/data/real.
ff_add_test(test_log_v1 SOURCES lab_log_v1_test.cpp LIBS ff_log LABELS unit)
ff_add_test(test_lab_log_v1_realdata SOURCES lab_log_v1_realdata_test.cpp LIBS ff_lab LABELS realdata)
ff_add_test(test_lab_differentiate SOURCES lab_differentiate_test.cpp LIBS ff_lab LABELS unit)
ff_add_test(test_lab_stats SOURCES lab_stats_test.cpp LIBS ff_lab LABELS unit)
ff_add_test(test_lab_least_squares SOURCES lab_least_squares_test.cpp LIBS ff_lab LABELS unit)

# ffmodel commands (process tests and in-process engine tests).
if(TARGET ffmodel)
  ff_add_test(test_ffmodel_model_dynamics SOURCES ffmodel_model_dynamics_test.cpp
              LIBS ff_config ff_model nlohmann_json::nlohmann_json LABELS process)
  target_compile_definitions(test_ffmodel_model_dynamics PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_model_dynamics ffmodel)
endif()
if(TARGET ff_modellab)
  # The proof on simulated data with a hidden effect (in-process PlantSim).
  ff_add_test(test_lab_hidden_effect SOURCES lab_hidden_effect_test.cpp LIBS ff_modellab ff_config ff_model LABELS lab)
  # Kt calibration from static holds with a known payload (in-process PlantSim, thesis 001 eq. 6.4).
  ff_add_test(test_lab_kt_calibration SOURCES lab_kt_calibration_test.cpp LIBS ff_modellab ff_config ff_model LABELS lab)
  # No claimed candidate breaks a physical bound on the real Panda log.
  ff_add_test(test_lab_panda_plausibility SOURCES lab_panda_plausibility_test.cpp LIBS ff_modellab ff_config ff_model
              LABELS realdata)
endif()
if(TARGET ffmodel)
  ff_add_test(test_ffmodel_panda_realdata SOURCES ffmodel_panda_realdata_test.cpp
              LIBS nlohmann_json::nlohmann_json LABELS realdata)
  target_compile_definitions(test_ffmodel_panda_realdata PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_panda_realdata ffmodel)
endif()
if(TARGET ffmodel)
  ff_add_test(test_ffmodel_lab_process SOURCES ffmodel_lab_process_test.cpp
              LIBS ff_config ff_model ff_log nlohmann_json::nlohmann_json LABELS process)
  target_compile_definitions(test_ffmodel_lab_process PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_lab_process ffmodel)
endif()
if(TARGET ffmodel)
  # Rows in teach (a hand acts) are not scored: the log's mode column.
  ff_add_test(test_ffmodel_mode_exclusion SOURCES ffmodel_mode_exclusion_test.cpp
              LIBS ff_config ff_model ff_log nlohmann_json::nlohmann_json LABELS process)
  target_compile_definitions(test_ffmodel_mode_exclusion PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_mode_exclusion ffmodel)
endif()
if(TARGET ffmodel)
  ff_add_test(test_ffmodel_kt_process SOURCES ffmodel_kt_process_test.cpp
              LIBS ff_lab ff_config ff_model ff_log nlohmann_json::nlohmann_json LABELS process)
  target_compile_definitions(test_ffmodel_kt_process PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_kt_process ffmodel)
endif()
find_package(PNG)
if(TARGET ffmodel AND PNG_FOUND)
  ff_add_test(test_ffmodel_report SOURCES ffmodel_report_test.cpp
              LIBS ff_config ff_model ff_log PNG::PNG LABELS process)
  target_compile_definitions(test_ffmodel_report PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_report ffmodel)
endif()
if(TARGET ff_modellab)
  # Rigid-body identification: regressor oracle, base parameters, physical fit (simulated arms).
  ff_add_test(test_lab_rigid_body SOURCES lab_rigid_body_test.cpp LIBS ff_modellab ff_config ff_model LABELS unit)
  ff_add_test(test_lab_convex_fit SOURCES lab_convex_fit_test.cpp LIBS ff_modellab ff_model LABELS unit)
endif()
if(TARGET ffmodel)
  ff_add_test(test_ffmodel_rigid_body_realdata SOURCES ffmodel_rigid_body_realdata_test.cpp
              LIBS nlohmann_json::nlohmann_json LABELS realdata)
  target_compile_definitions(test_ffmodel_rigid_body_realdata PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_rigid_body_realdata ffmodel)
endif()
if(TARGET ffmodel)
  # ffmodel fit: the loop in one command (finds, writes, reports; nothing on noise; exit codes).
  ff_add_test(test_ffmodel_fit_process SOURCES ffmodel_fit_process_test.cpp
              LIBS ff_config ff_model ff_log nlohmann_json::nlohmann_json LABELS process)
  target_compile_definitions(test_ffmodel_fit_process PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_fit_process ffmodel)
endif()
if(TARGET ff_modellab)
  # The external torque estimate on the real Panda log stays within the lab's residual (issue 11).
  ff_add_test(test_external_torque_panda_realdata SOURCES external_torque_panda_realdata_test.cpp
              LIBS ff_modellab ff_config ff_model LABELS realdata)
endif()
if(TARGET ffmodel)
  # ffmodel compare scores an external torque estimate against the truth (issue 11).
  ff_add_test(test_ffmodel_external_score SOURCES ffmodel_external_score_test.cpp
              LIBS ff_modellab nlohmann_json::nlohmann_json LABELS process)
  target_compile_definitions(test_ffmodel_external_score PRIVATE FFMODEL_EXE="$<TARGET_FILE:ffmodel>")
  add_dependencies(test_ffmodel_external_score ffmodel)
endif()

find_package(GTest REQUIRED)
# Every test runs with OpenMP's threads sleeping, not spinning, while they wait at a barrier.
# ctest -j2 on a 2-core machine runs two processes of two threads each: a spinning thread then
# burns the core that the thread it waits for needs, and a test of 1 s took 48-87 s (the whole
# suite 345 s against 108 s passive; a CLI test passed its child's 20 s limit in CI, stop 14).
# Results do not depend on it (the same bits either way); `sim` itself keeps OpenMP's default.
set(GRANFLOW_TEST_ENVIRONMENT "OMP_WAIT_POLICY=passive")
add_executable(granflow_tests
  test_contact_law.cpp
  test_engine.cpp
  test_checkpoint.cpp
  test_forces.cpp
  test_cli.cpp
  test_parameter_edges.cpp
  test_campaign.cpp
  test_serial_worker.cpp
  test_thread_balance.cpp
  test_team_barrier.cpp
  test_bench.cpp
  test_trajectory_store.cpp
  test_uncached_writes.cpp)
target_link_libraries(granflow_tests PRIVATE granflow_sim GTest::gtest_main)
target_compile_options(granflow_tests PRIVATE ${GRANFLOW_WARNINGS})
# test_cli.cpp runs the `sim` program itself.
target_compile_definitions(granflow_tests PRIVATE GRANFLOW_SIM_BINARY="$<TARGET_FILE:sim>")
add_dependencies(granflow_tests sim)
# test_campaign.cpp reads the presets in data/campaigns.
target_compile_definitions(granflow_tests PRIVATE GRANFLOW_CAMPAIGN_PRESETS="${PROJECT_SOURCE_DIR}/data/campaigns")
include(GoogleTest)
gtest_discover_tests(granflow_tests DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "${GRANFLOW_TEST_ENVIRONMENT}")

# Fault injection: an uninterrupted run and one killed (SIGKILL, SIGTERM) and resumed many times
# must give identical trajectories (tests/fault/kill_resume.sh; a third argument replays a seed).
add_test(NAME fault_kill_resume
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fault/kill_resume.sh $<TARGET_FILE:sim> ${CMAKE_CURRENT_BINARY_DIR}/fault-work)
set_tests_properties(fault_kill_resume PROPERTIES TIMEOUT 300)
# A full disk: writes refused with ENOSPC (a preloaded shim) in each kind of file, and a small
# tmpfs where mounting is permitted; the run stops cleanly and resumes identical.
add_library(granflow_enospc_shim MODULE fault/enospc_shim.c)
target_link_libraries(granflow_enospc_shim PRIVATE ${CMAKE_DL_LIBS})
add_test(NAME fault_full_disk
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fault/full_disk.sh $<TARGET_FILE:sim> $<TARGET_FILE:granflow_enospc_shim>
          ${CMAKE_CURRENT_BINARY_DIR}/full-disk-work)
set_tests_properties(fault_full_disk PROPERTIES TIMEOUT 900)
# A physicist's h5py reads of trajectory.h5, also after moving the run and deleting a segment.
add_test(NAME h5py_trajectory
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/python/run_h5py_test.sh $<TARGET_FILE:sim> ${CMAKE_CURRENT_BINARY_DIR}/h5py-work)
set_tests_properties(h5py_trajectory PROPERTIES TIMEOUT 120)

# The analyze program's tests (analyze/ links granflow_common only, never the engine).
add_executable(granflow_analyze_tests
  test_analyze_autocorr.cpp
  test_analyze_progress.cpp
  test_analyze_fit.cpp
  test_analyze_filter.cpp
  test_analyze_exponents.cpp
  test_analyze_tables.cpp
  test_analyze_cli.cpp)
target_link_libraries(granflow_analyze_tests PRIVATE granflow_analyze GTest::gtest_main)
target_compile_options(granflow_analyze_tests PRIVATE ${GRANFLOW_WARNINGS})
target_compile_definitions(granflow_analyze_tests PRIVATE GRANFLOW_ANALYZE_BINARY="$<TARGET_FILE:analyze>"
                           GRANFLOW_SIM_BINARY="$<TARGET_FILE:sim>" GRANFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(granflow_analyze_tests analyze sim)
gtest_discover_tests(granflow_analyze_tests DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "${GRANFLOW_TEST_ENVIRONMENT}")

# The committed quick-campaign results stay reproducible: `analyze report` and `analyze table`
# on data/results/quick/summary.json must give the committed tables, fits and plot data byte for
# byte (tests/results/check_report.sh; docs/RESULTS.md).
add_test(NAME results_quick_reproducible
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/results/check_report.sh $<TARGET_FILE:analyze>
          ${PROJECT_SOURCE_DIR}/data/results/quick ${CMAKE_CURRENT_BINARY_DIR}/results-work)
set_tests_properties(results_quick_reproducible PROPERTIES TIMEOUT 120)

# The tests added here by add_test (gtest's are discovered at test time, above).
get_property(granflow_added_tests DIRECTORY PROPERTY TESTS)
set_tests_properties(${granflow_added_tests} PROPERTIES ENVIRONMENT "${GRANFLOW_TEST_ENVIRONMENT}")

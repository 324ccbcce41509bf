find_package(GTest REQUIRED)
add_executable(granflow_tests
  test_contact_law.cpp
  test_engine.cpp
  test_checkpoint.cpp
  test_cli.cpp)
target_link_libraries(granflow_tests PRIVATE granflow_sim GTest::gtest_main)
target_compile_options(granflow_tests PRIVATE ${GRANFLOW_WARNINGS})
# test_cli.cpp runs the `sim` program itself.
target_compile_definitions(granflow_tests PRIVATE GRANFLOW_SIM_BINARY="$<TARGET_FILE:sim>")
add_dependencies(granflow_tests sim)
include(GoogleTest)
gtest_discover_tests(granflow_tests DISCOVERY_TIMEOUT 60)

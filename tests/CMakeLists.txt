find_package(GTest REQUIRED)
add_executable(granflow_tests
  test_contact_law.cpp)
target_link_libraries(granflow_tests PRIVATE granflow_sim GTest::gtest_main)
target_compile_options(granflow_tests PRIVATE ${GRANFLOW_WARNINGS})
include(GoogleTest)
gtest_discover_tests(granflow_tests DISCOVERY_TIMEOUT 60)

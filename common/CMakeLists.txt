add_library(granflow_common
  parameters.cpp parameter_options.cpp h5.cpp observables.cpp summary.cpp run_directory.cpp sealed_data.cpp serial_worker.cpp trajectory_store.cpp uncached_writes.cpp)
target_include_directories(granflow_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/generated)
target_include_directories(granflow_common SYSTEM PUBLIC ${HDF5_INCLUDE_DIRS})
target_link_libraries(granflow_common PUBLIC ${HDF5_C_LIBRARIES} Threads::Threads Boost::program_options fmt::fmt nlohmann_json::nlohmann_json)
target_compile_options(granflow_common PRIVATE ${GRANFLOW_WARNINGS})
add_dependencies(granflow_common granflow_version)
# The trajectory store's staging shares the copy among the engine's threads.
if(GRANFLOW_OPENMP)
  target_link_libraries(granflow_common PUBLIC OpenMP::OpenMP_CXX)
endif()

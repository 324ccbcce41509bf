add_library(granflow_sim
  state.cpp contact_law.cpp neighbor_list.cpp forces.cpp integrator.cpp preparation.cpp sampling.cpp protocol.cpp
  checkpoint.cpp run.cpp bench.cpp campaign.cpp)
target_include_directories(granflow_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granflow_sim PUBLIC granflow_common)
if(GRANFLOW_OPENMP)
  target_link_libraries(granflow_sim PUBLIC OpenMP::OpenMP_CXX)
endif()
target_compile_options(granflow_sim PRIVATE ${GRANFLOW_WARNINGS})

add_executable(sim main.cpp)
target_link_libraries(sim PRIVATE granflow_sim)
target_compile_options(sim PRIVATE ${GRANFLOW_WARNINGS})

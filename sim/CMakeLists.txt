add_library(granflow_sim
  state.cpp contact_law.cpp neighbor_list.cpp pair_kernel.cpp thread_balance.cpp forces.cpp integrator.cpp preparation.cpp sampling.cpp
  protocol.cpp checkpoint.cpp run.cpp verify.cpp bench.cpp thread_round_trip.cpp cost.cpp campaign.cpp)
# The pair kernel's lane builds (sim/pair_kernel.hpp), on x86-64: each file for its instruction
# set (without FMA contraction, as everything: top-level CMakeLists.txt), so that every lane rounds as the
# scalar law does. The program picks one at run time from the CPU.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  target_sources(granflow_sim PRIVATE pair_kernel_avx2.cpp pair_kernel_avx512.cpp)
  set_source_files_properties(pair_kernel_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2")
  set_source_files_properties(pair_kernel_avx512.cpp PROPERTIES COMPILE_OPTIONS "-mavx512f")
  target_compile_definitions(granflow_sim PRIVATE GRANFLOW_PAIR_LANES=1)
else()
  target_compile_definitions(granflow_sim PRIVATE GRANFLOW_PAIR_LANES=0)
endif()
# sqrt without the errno branch; the same correctly rounded result.
set_source_files_properties(pair_kernel.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno")
target_include_directories(granflow_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granflow_sim PUBLIC granflow_common)
if(GRANFLOW_OPENMP)
  target_link_libraries(granflow_sim PUBLIC OpenMP::OpenMP_CXX)
endif()
# FP exceptions are never inspected: lets loops with selects vectorise (the same values). No FMA
# contraction: the top-level CMakeLists.txt.
target_compile_options(granflow_sim PRIVATE ${GRANFLOW_WARNINGS} -fno-trapping-math)

add_executable(sim main.cpp)
target_link_libraries(sim PRIVATE granflow_sim)
target_compile_options(sim PRIVATE ${GRANFLOW_WARNINGS})

# Fuzz targets of the readers of granflow's input and run data (README.md here).
# Each target NAME.cpp defines LLVMFuzzerTestOneInput and becomes
#   NAME_replay  (always): NAME.cpp + replay_main.cpp, a plain program that runs the inputs
#                named on its command line; CTest runs it over corpus/NAME and regressions/NAME
#   NAME         (GRANFLOW_FUZZ=ON, clang): NAME.cpp linked with libFuzzer, run by scripts/test-fuzz
add_library(granflow_fuzz_support STATIC fuzz_support.cpp)
target_link_libraries(granflow_fuzz_support PUBLIC granflow_common)
target_compile_options(granflow_fuzz_support PRIVATE ${GRANFLOW_WARNINGS})
target_compile_definitions(granflow_fuzz_support PRIVATE GRANFLOW_FUZZ_FIXTURES="${CMAKE_CURRENT_SOURCE_DIR}/fixtures")

if(GRANFLOW_FUZZ)
  # The structure-aware HDF5 mutator calls libFuzzer's LLVMFuzzerMutate: fuzz targets only.
  add_library(granflow_fuzz_mutator STATIC h5_mutator.cpp)
  target_link_libraries(granflow_fuzz_mutator PUBLIC granflow_fuzz_support)
  target_compile_options(granflow_fuzz_mutator PRIVATE ${GRANFLOW_WARNINGS})
endif()

# A new regressions/NAME folder is picked up at the next build.
file(GLOB granflow_fuzz_regression_dirs CONFIGURE_DEPENDS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/regressions/*)

set(GRANFLOW_FUZZ_TARGET_NAMES "")
function(granflow_fuzz_target name)  # further arguments: the libraries it needs
  add_executable(${name}_replay ${name}.cpp replay_main.cpp)
  target_link_libraries(${name}_replay PRIVATE granflow_fuzz_support ${ARGN})
  target_compile_options(${name}_replay PRIVATE ${GRANFLOW_WARNINGS})
  if(GRANFLOW_TESTS)
    set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
      list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    endif()
    add_test(NAME fuzz_replay_${name} COMMAND ${name}_replay ${inputs})
    # Under GRANFLOW_SANITIZE, libhdf5's own leaks on damaged inputs are suppressed (lsan.supp).
    set_tests_properties(fuzz_replay_${name} PROPERTIES TIMEOUT 120
                         ENVIRONMENT "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp:print_suppressions=0")
  endif()
  if(GRANFLOW_FUZZ)
    add_executable(${name} ${name}.cpp)
    target_link_libraries(${name} PRIVATE granflow_fuzz_mutator granflow_fuzz_support ${ARGN})
    target_compile_options(${name} PRIVATE ${GRANFLOW_WARNINGS})
    target_compile_definitions(${name} PRIVATE GRANFLOW_LIBFUZZER)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  endif()
  set(GRANFLOW_FUZZ_TARGET_NAMES ${GRANFLOW_FUZZ_TARGET_NAMES} ${name} PARENT_SCOPE)
endfunction()

granflow_fuzz_target(fuzz_ini granflow_common)
granflow_fuzz_target(fuzz_checkpoint granflow_sim)
granflow_fuzz_target(fuzz_campaign_ini granflow_sim)
granflow_fuzz_target(fuzz_trajectory granflow_analyze granflow_sim)
granflow_fuzz_target(fuzz_segment granflow_analyze granflow_sim)
granflow_fuzz_target(fuzz_observables granflow_common)
granflow_fuzz_target(fuzz_status_json granflow_sim)
granflow_fuzz_target(fuzz_summary_json granflow_analyze)
granflow_fuzz_target(fuzz_summary_csv granflow_analyze)

# The list scripts/test-fuzz runs, one name per line.
string(REPLACE ";" "\n" granflow_fuzz_list "${GRANFLOW_FUZZ_TARGET_NAMES}")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/targets.txt "${granflow_fuzz_list}\n")

pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3)
find_package(GSL REQUIRED)

# The analysis library: reads run directories through common/ (never the engine in sim/).
add_library(granflow_analyze
  trajectory_blocks.cpp autocorrelation.cpp least_squares.cpp block_average.cpp run_record.cpp inputs.cpp decorrelation_fit.cpp homogeneity.cpp
  exponents.cpp phase_boundary.cpp tables.cpp plots.cpp report.cpp output.cpp commands.cpp progress.cpp)
target_include_directories(granflow_analyze PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(granflow_analyze PUBLIC granflow_common PkgConfig::FFTW3 GSL::gsl)
target_compile_options(granflow_analyze PRIVATE ${GRANFLOW_WARNINGS})
target_compile_definitions(granflow_analyze PRIVATE GRANFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

add_executable(analyze main.cpp)
target_link_libraries(analyze PRIVATE granflow_analyze)
target_compile_options(analyze PRIVATE ${GRANFLOW_WARNINGS})

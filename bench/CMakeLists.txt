find_package(benchmark REQUIRED)
add_executable(bench_kernels bench_kernels.cpp)
target_link_libraries(bench_kernels PRIVATE granflow_sim benchmark::benchmark)
target_compile_options(bench_kernels PRIVATE ${GRANFLOW_WARNINGS})

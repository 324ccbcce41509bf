find_package(benchmark REQUIRED)
add_executable(bench_kernels bench_kernels.cpp)
target_link_libraries(bench_kernels PRIVATE granflow_sim benchmark::benchmark)
target_compile_options(bench_kernels PRIVATE ${GRANFLOW_WARNINGS})

# analyze's long-archive benchmark (scripts/bench-analyze): a synthetic run directory written
# through common/'s store, and the plain read of its velocities that autocorr is compared with.
add_executable(make_archive make_archive.cpp)
target_link_libraries(make_archive PRIVATE granflow_common)
target_compile_options(make_archive PRIVATE ${GRANFLOW_WARNINGS})
add_executable(read_archive read_archive.cpp)
target_link_libraries(read_archive PRIVATE granflow_common)
target_compile_options(read_archive PRIVATE ${GRANFLOW_WARNINGS})
# analyze's autocorrelation kernels, per grain.
add_executable(bench_autocorr bench_autocorr.cpp)
target_link_libraries(bench_autocorr PRIVATE granflow_analyze benchmark::benchmark)
target_compile_options(bench_autocorr PRIVATE ${GRANFLOW_WARNINGS})
# What writing a trajectory costs computing threads, through the page cache or around it.
add_executable(io_interference io_interference.cpp)
target_link_libraries(io_interference PRIVATE granflow_common)
target_compile_options(io_interference PRIVATE ${GRANFLOW_WARNINGS})

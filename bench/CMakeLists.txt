file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(BENCH_SOURCES)
  add_executable(llmaterial_bench ${BENCH_SOURCES})
  target_link_libraries(llmaterial_bench PRIVATE llmaterial_dsp benchmark::benchmark)
  target_compile_options(llmaterial_bench PRIVATE -O3)
endif()

# Knowledge-base benchmarks (ingest, hybrid query, built-in identification): a separate binary.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/rag/CMakeLists.txt)
  add_subdirectory(rag)
endif()

# End-to-end load test of the daemon (a child `llmaterial serve`): docs/performance.md.
add_executable(daemon_load load/daemon_load.cpp)
target_link_libraries(daemon_load PRIVATE llmaterial_daemon llmaterial_pipeline llmaterial_sim llmaterial_llm Boost::system Threads::Threads)
add_dependencies(daemon_load llmaterial)

# The live path: ingest at the DCA1000's line rate over loopback, and frame-to-parameters latency
# through a child `llmaterial serve` (docs/performance.md "Live path").
add_executable(live_bench live/live_bench.cpp)
target_link_libraries(live_bench PRIVATE llmaterial_ingest llmaterial_llm llmaterial_sim Boost::system Threads::Threads)
target_compile_options(live_bench PRIVATE -O2)
add_dependencies(live_bench llmaterial)

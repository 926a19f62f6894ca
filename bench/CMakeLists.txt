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

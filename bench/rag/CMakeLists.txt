# Knowledge-base benchmarks: PDF ingest (pages/s) and hybrid query latency at 50,000 chunks.
# Run: llmaterial_rag_bench (figures and commands in docs/performance.md, "Knowledge base").
add_executable(llmaterial_rag_bench bench_rag.cpp)
target_link_libraries(llmaterial_rag_bench PRIVATE llmaterial_rag benchmark::benchmark)
# the PDF writer the unit tests use, so the benchmark reads a real PDF it made itself
target_include_directories(llmaterial_rag_bench PRIVATE ${CMAKE_SOURCE_DIR}/tests/unit/rag)
target_compile_options(llmaterial_rag_bench PRIVATE -O2)
target_compile_definitions(llmaterial_rag_bench PRIVATE LLMATERIAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

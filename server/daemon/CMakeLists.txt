# llmaterial_daemon: `llmaterial serve` — HTTP/1.1 + WebSocket (Asio/Beast), jobs on a worker
# pool, the daemon's SQLite history, metrics.
file(GLOB DAEMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(llmaterial_daemon ${DAEMON_SOURCES})
target_include_directories(llmaterial_daemon PUBLIC include)
target_link_libraries(llmaterial_daemon PUBLIC llmaterial_pipeline llmaterial_llm llmaterial_sim llmaterial_ingest
  nlohmann_json::nlohmann_json PkgConfig::SQLITE3 spdlog::spdlog Boost::system Threads::Threads)
target_compile_definitions(llmaterial_daemon PUBLIC LLMATERIAL_WEB_DIR="${CMAKE_SOURCE_DIR}/web")

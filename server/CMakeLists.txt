# llmaterial_server: the glue (pipeline, JSON shapes, files, CLI commands; later HTTP/WS).
file(GLOB SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB KB_DOCS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/kb_docs/*.md)
set(KB_EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/kb_docs_embedded.cpp)
add_custom_command(OUTPUT ${KB_EMBEDDED}
  COMMAND ${CMAKE_COMMAND} -DKB_DIR=${CMAKE_SOURCE_DIR}/kb_docs -DOUT=${KB_EMBEDDED}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_kb_docs.cmake
  DEPENDS ${KB_DOCS} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_kb_docs.cmake
  COMMENT "Embedding kb_docs/*.md")
add_library(llmaterial_server ${SERVER_SOURCES} ${KB_EMBEDDED})
target_include_directories(llmaterial_server PUBLIC include)
target_link_libraries(llmaterial_server PUBLIC llmaterial_dsp llmaterial_rag nlohmann_json::nlohmann_json
  spdlog::spdlog ZLIB::ZLIB Boost::system Threads::Threads)
target_compile_definitions(llmaterial_server PUBLIC LLMATERIAL_KB_DOCS_DIR="${CMAKE_SOURCE_DIR}/kb_docs"
  LLMATERIAL_CONFIG_DIR="${CMAKE_SOURCE_DIR}/config")
target_compile_definitions(llmaterial_server PUBLIC LLMATERIAL_VERSION="${PROJECT_VERSION}")

add_executable(llmaterial main.cpp)
target_link_libraries(llmaterial PRIVATE llmaterial_server CLI11::CLI11)

# llmaterial_pipeline: capture bytes → analysis → identification, the contract JSON, files, maps.
# dsp + rag only: no Boost, no sockets (the reasoner and the embedder are injected).
file(GLOB PIPELINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB KB_DOCS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/kb_docs/*.md)
set(KB_EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/kb_docs_embedded.cpp)
add_custom_command(OUTPUT ${KB_EMBEDDED}
  COMMAND ${CMAKE_COMMAND} -DKB_DIR=${CMAKE_SOURCE_DIR}/kb_docs -DOUT=${KB_EMBEDDED}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_kb_docs.cmake
  DEPENDS ${KB_DOCS} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_kb_docs.cmake
  COMMENT "Embedding kb_docs/*.md")
add_library(llmaterial_pipeline ${PIPELINE_SOURCES} ${KB_EMBEDDED})
target_include_directories(llmaterial_pipeline PUBLIC include)
target_link_libraries(llmaterial_pipeline PUBLIC llmaterial_dsp llmaterial_rag nlohmann_json::nlohmann_json
  tl::expected ZLIB::ZLIB)
target_compile_definitions(llmaterial_pipeline PUBLIC LLMATERIAL_VERSION="${PROJECT_VERSION}")

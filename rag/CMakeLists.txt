# llmaterial_rag: documents, chunks, the SQLite knowledge store, embedders, retrieval and the
# built-in reasoner. Pure: no sockets; files only as bytes handed in, SQLite at the path given.
file(GLOB RAG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(llmaterial_rag ${RAG_SOURCES})
target_include_directories(llmaterial_rag PUBLIC include)
target_link_libraries(llmaterial_rag PUBLIC tl::expected nlohmann_json::nlohmann_json
  PRIVATE llmaterial_physics PkgConfig::SQLITE3 PkgConfig::POPPLER_CPP Threads::Threads)
target_compile_options(llmaterial_rag PRIVATE -O2)

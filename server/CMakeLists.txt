# llmaterial_server: the glue (pipeline, JSON shapes, files, CLI commands; later HTTP/WS).
file(GLOB SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(llmaterial_server ${SERVER_SOURCES})
target_include_directories(llmaterial_server PUBLIC include)
target_link_libraries(llmaterial_server PUBLIC llmaterial_dsp nlohmann_json::nlohmann_json
  spdlog::spdlog ZLIB::ZLIB Threads::Threads)
target_compile_definitions(llmaterial_server PUBLIC LLMATERIAL_VERSION="${PROJECT_VERSION}")

add_executable(llmaterial main.cpp)
target_link_libraries(llmaterial PRIVATE llmaterial_server CLI11::CLI11)

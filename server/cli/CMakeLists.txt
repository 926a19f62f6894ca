# llmaterial_cli: one file per subcommand; main.cpp only dispatches.
file(GLOB CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(llmaterial_cli ${CLI_SOURCES})
target_include_directories(llmaterial_cli PUBLIC include)
target_link_libraries(llmaterial_cli PUBLIC llmaterial_daemon llmaterial_llm llmaterial_sim llmaterial_pipeline
  CLI11::CLI11 spdlog::spdlog)
target_compile_definitions(llmaterial_cli PUBLIC LLMATERIAL_CONFIG_DIR="${CMAKE_SOURCE_DIR}/config")

add_executable(llmaterial main.cpp)
target_link_libraries(llmaterial PRIVATE llmaterial_cli)

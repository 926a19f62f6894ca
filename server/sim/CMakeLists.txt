# llmaterial_sim: scene JSON, presets, truth and the simulated dataset writer.
file(GLOB SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(llmaterial_sim ${SIM_SOURCES})
target_include_directories(llmaterial_sim PUBLIC include)
target_link_libraries(llmaterial_sim PUBLIC llmaterial_pipeline llmaterial_dsp nlohmann_json::nlohmann_json)

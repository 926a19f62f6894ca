# llmaterial_llm: HTTP client (Beast), Ollama and OpenAI-compatible chat and embeddings, the
# endpoint pool, the prompt, and the reasoner/embedder factories the pipeline is handed.
file(GLOB LLM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(llmaterial_llm ${LLM_SOURCES})
target_include_directories(llmaterial_llm PUBLIC include)
target_link_libraries(llmaterial_llm PUBLIC llmaterial_pipeline llmaterial_rag nlohmann_json::nlohmann_json
  Boost::system Threads::Threads)

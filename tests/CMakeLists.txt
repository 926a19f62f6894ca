# One gtest binary per module; ctest labels: unit (fast), integration, browser.
include(GoogleTest)

file(GLOB DSP_UNIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/dsp/*.cpp)
add_executable(dsp_unit_tests ${DSP_UNIT_SOURCES})
target_link_libraries(dsp_unit_tests PRIVATE llmaterial_dsp GTest::gtest GTest::gtest_main)
target_compile_definitions(dsp_unit_tests PRIVATE
  LLMATERIAL_SHARED_DIR="${LLMATERIAL_SHARED_DIR}"
  LLMATERIAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(dsp_unit_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)

file(GLOB RAG_UNIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/rag/*.cpp)
if(RAG_UNIT_SOURCES)
  add_executable(rag_unit_tests ${RAG_UNIT_SOURCES})
  target_link_libraries(rag_unit_tests PRIVATE llmaterial_rag GTest::gtest GTest::gtest_main)
  target_compile_definitions(rag_unit_tests PRIVATE
    LLMATERIAL_SHARED_DIR="${LLMATERIAL_SHARED_DIR}"
    LLMATERIAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  gtest_discover_tests(rag_unit_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
endif()

# Test doubles (fake Ollama / OpenAI-compatible servers speaking the real wire formats).
file(GLOB DOUBLES_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/doubles/*.cpp)
if(DOUBLES_SOURCES)
  add_library(llmaterial_test_doubles STATIC ${DOUBLES_SOURCES})
  target_include_directories(llmaterial_test_doubles PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/doubles)
  target_link_libraries(llmaterial_test_doubles PUBLIC nlohmann_json::nlohmann_json Boost::system Threads::Threads)
endif()

file(GLOB INTEGRATION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/integration/*.cpp)
if(INTEGRATION_SOURCES)
  add_executable(integration_tests ${INTEGRATION_SOURCES})
  target_link_libraries(integration_tests PRIVATE llmaterial_cli llmaterial_daemon llmaterial_llm llmaterial_sim llmaterial_pipeline llmaterial_dsp GTest::gtest GTest::gtest_main)
  if(TARGET llmaterial_test_doubles)
    target_link_libraries(integration_tests PRIVATE llmaterial_test_doubles)
  endif()
  target_compile_definitions(integration_tests PRIVATE
    LLMATERIAL_SHARED_DIR="${LLMATERIAL_SHARED_DIR}"
    LLMATERIAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    LLMATERIAL_CLI="$<TARGET_FILE:llmaterial>")
  add_dependencies(integration_tests llmaterial)
  gtest_discover_tests(integration_tests PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)
endif()

# Server pieces that need no socket (multipart, history store, metrics, outbound queue, the LLM
# stream splitter).
file(GLOB DAEMON_UNIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/daemon/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/unit/llm/*.cpp)
if(DAEMON_UNIT_SOURCES)
  add_executable(daemon_unit_tests ${DAEMON_UNIT_SOURCES})
  target_link_libraries(daemon_unit_tests PRIVATE llmaterial_daemon GTest::gtest GTest::gtest_main)
  gtest_discover_tests(daemon_unit_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
endif()

# Browser tests (tests/browser): the dashboard in Debian's chromium, driven by playwright-core,
# against the real daemon and a stand-alone fake Ollama (the fake_ollama double as a process).
if(TARGET llmaterial_test_doubles)
  add_executable(fake_llm_server ${CMAKE_CURRENT_SOURCE_DIR}/browser/fake_llm_server.cpp)
  target_link_libraries(fake_llm_server PRIVATE llmaterial_test_doubles)
endif()

# The dashboard in a real browser: node's test runner drives Debian's chromium (playwright-core,
# installed by docker/install-deps.sh with npm ci in tests/browser) against the real daemon on an
# ephemeral port and fake_llm_server. Screenshots go to the build tree as artifacts.
find_program(LLMATERIAL_NODE node)
if(LLMATERIAL_NODE AND TARGET fake_llm_server)
  set(LLMATERIAL_BROWSER_ARTIFACTS "${CMAKE_BINARY_DIR}/browser-artifacts")
  add_test(NAME browser_dashboard
           COMMAND ${LLMATERIAL_NODE} --test dashboard.test.mjs
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/browser)
  set_tests_properties(browser_dashboard PROPERTIES
    LABELS browser
    TIMEOUT 600
    ENVIRONMENT "LLMATERIAL_CLI=$<TARGET_FILE:llmaterial>;FAKE_LLM_SERVER=$<TARGET_FILE:fake_llm_server>;LLMATERIAL_SHARED_DIR=${LLMATERIAL_SHARED_DIR};LLMATERIAL_BROWSER_ARTIFACTS=${LLMATERIAL_BROWSER_ARTIFACTS}")
elseif(NOT LLMATERIAL_NODE)
  message(STATUS "node not found: the browser test (browser_dashboard) is not registered; run docker/install-deps.sh")
endif()

# The live path's I/O (server/ingest): protocol codecs and the stream assembler in memory, the
# DCA1000 link and the radar CLI against the emulators over real loopback sockets and real ptys.
file(GLOB INGEST_UNIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/ingest/*.cpp)
if(INGEST_UNIT_SOURCES)
  add_executable(ingest_unit_tests ${INGEST_UNIT_SOURCES})
  target_link_libraries(ingest_unit_tests PRIVATE llmaterial_ingest GTest::gtest GTest::gtest_main)
  target_compile_definitions(ingest_unit_tests PRIVATE
    LLMATERIAL_SHARED_DIR="${LLMATERIAL_SHARED_DIR}"
    LLMATERIAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  gtest_discover_tests(ingest_unit_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
endif()

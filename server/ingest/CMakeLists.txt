# llmaterial_ingest: the live radar path's I/O — the DCA1000 control and data protocols over UDP,
# the stream assembler (datagrams → frames by stream offset, loss counted), the radar's serial CLI,
# file replay, and the hardware-free emulators (a DCA1000 on UDP, the radar firmware on a pty).
# Boost.Asio + pipeline's error type; no DSP here: frames are handed to the daemon's workers.
file(GLOB INGEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(llmaterial_ingest ${INGEST_SOURCES})
target_include_directories(llmaterial_ingest PUBLIC include)
target_link_libraries(llmaterial_ingest PUBLIC llmaterial_pipeline Boost::system Threads::Threads
  PRIVATE util)

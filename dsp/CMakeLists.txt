# llmaterial_dsp: pure signal processing and physics. Eigen + FFTW only; no files, sockets or
# environment are read here: callers hand in bytes and get values back.
# llmaterial_physics: the reflection formulas (eq. 8, 15/16, walls), header-only, shared with
# llmaterial_rag so that they exist once while dsp and rag stay apart.
add_library(llmaterial_physics INTERFACE)
target_include_directories(llmaterial_physics INTERFACE physics/include)

add_library(llmaterial_dsp
  src/radar_config.cpp
  src/geometry.cpp
  src/capture_codec.cpp
  src/frame_source.cpp
  src/frame_processor.cpp
  src/frame_processor_run.cpp
  src/frame_processor_detect.cpp
  src/frame_processor_measure.cpp
  src/frame_processor_angle.cpp
  src/frame_processor_kernels.cpp
  src/cfar.cpp
  src/beamforming.cpp
  src/target_detector.cpp
  src/physical_optics.cpp
  src/fresnel.cpp
  src/em_estimation.cpp
  src/simulator.cpp
)
target_include_directories(llmaterial_dsp PUBLIC include)
target_link_libraries(llmaterial_dsp PUBLIC llmaterial_physics Eigen3::Eigen tl::expected PRIVATE PkgConfig::FFTW3F Threads::Threads)
target_compile_options(llmaterial_dsp PRIVATE -O3)

cmake_minimum_required(VERSION 3.25)
project(llmaterial VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

option(LLMATERIAL_BUILD_TESTS "Build the GoogleTest suites" ON)
option(LLMATERIAL_BUILD_BENCH "Build the Google Benchmark targets" ON)
option(LLMATERIAL_SANITIZE "Build with ASan and UBSan" OFF)

if(LLMATERIAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
add_compile_options(-Wall -Wextra -Wpedantic -Wno-unused-parameter)

# Every dependency is a Debian package (docker/install-deps.sh); nothing is downloaded.
find_package(PkgConfig REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)
find_package(tl-expected REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Threads REQUIRED)

# Where tests find the real captures of ../shared/data/real (never copied into the repository).
set(LLMATERIAL_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH "The shared reference folder")

add_subdirectory(dsp)
add_subdirectory(server)

if(LLMATERIAL_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(LLMATERIAL_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

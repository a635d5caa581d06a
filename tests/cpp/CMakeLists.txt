# Native build of the firmware's protocol codec with its GoogleTest suite, corruption check and libFuzzer target.
cmake_minimum_required(VERSION 3.16)
project(jamrig_protocol_tests CXX)

option(JAMRIG_SANITIZE "build everything with -fsanitize=address,undefined" OFF)
option(JAMRIG_FUZZ "build the libFuzzer target (needs clang)" OFF)

get_filename_component(JAMRIG_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
set(FW_PROTO "${JAMRIG_ROOT}/firmware/src/protocol")
set(VECTORS_DIR "${JAMRIG_ROOT}/protocol/vectors")

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

set(WARN -Wall -Wextra -Werror)
if(JAMRIG_FUZZ)
  # coverage instrumentation for the code under test (libFuzzer's runtime links into fuzz_decode only)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(JAMRIG_SANITIZE)
  set(SAN -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_compile_options(${SAN})
  add_link_options(${SAN})
endif()

# The codec exactly as the firmware compiles it: C++11, no extensions, warnings are errors.
add_library(jamrig_proto STATIC
  "${FW_PROTO}/frame.cpp"
  cxx11_instantiate.cpp)
target_include_directories(jamrig_proto PUBLIC "${FW_PROTO}")
set_target_properties(jamrig_proto PROPERTIES CXX_STANDARD 11 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
target_compile_options(jamrig_proto PRIVATE ${WARN} -pedantic)

find_package(GTest REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
enable_testing()

# GoogleTest 1.12 needs C++14; the test code itself stays warning-free too.
add_executable(proto_test proto_test.cpp vectors.cpp)
target_link_libraries(proto_test PRIVATE jamrig_proto GTest::gtest nlohmann_json::nlohmann_json)
set_target_properties(proto_test PROPERTIES CXX_STANDARD 14 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
target_compile_options(proto_test PRIVATE ${WARN})
target_compile_definitions(proto_test PRIVATE JAMRIG_VECTORS_DIR="${VECTORS_DIR}")
add_test(NAME proto_test COMMAND proto_test --vectors=${VECTORS_DIR})

# Random multi-byte corruption of valid frames: how often does a corrupted frame get through?
add_executable(corrupt_check corrupt_check.cpp vectors.cpp)
target_link_libraries(corrupt_check PRIVATE jamrig_proto nlohmann_json::nlohmann_json)
set_target_properties(corrupt_check PROPERTIES CXX_STANDARD 14 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF)
target_compile_options(corrupt_check PRIVATE ${WARN})
add_test(NAME corrupt_check COMMAND corrupt_check ${VECTORS_DIR} 300000)

if(JAMRIG_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "JAMRIG_FUZZ needs clang++ (libFuzzer)")
  endif()
  add_executable(fuzz_decode fuzz_decode.cpp)
  target_link_libraries(fuzz_decode PRIVATE jamrig_proto)
  set_target_properties(fuzz_decode PROPERTIES CXX_STANDARD 14 CXX_STANDARD_REQUIRED ON)
  target_compile_options(fuzz_decode PRIVATE ${WARN} -fsanitize=fuzzer)
  target_link_options(fuzz_decode PRIVATE -fsanitize=fuzzer)
endif()

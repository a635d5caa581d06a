# Native unit tests of the portable firmware core (GoogleTest from Debian), built from firmware/sources.txt.
cmake_minimum_required(VERSION 3.16)
project(jamrig_firmware_native CXX)

set(CMAKE_CXX_STANDARD 17)  # googletest 1.17 (PlatformIO's) needs C++17; [env:native] builds with gnu++17
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(GTest REQUIRED)

set(FW ${CMAKE_CURRENT_SOURCE_DIR}/..)
# The portable part of the same source list the AVR build compiles (lines under src/core and src/protocol).
file(STRINGS ${FW}/sources.txt FW_LINES REGEX "^src/(core|protocol)/.*\\.cpp$")
set(CORE_SOURCES "")
foreach(line ${FW_LINES})
  list(APPEND CORE_SOURCES ${FW}/${line})
endforeach()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${FW}/sources.txt)

add_library(jamrig_core STATIC ${CORE_SOURCES})
target_compile_options(jamrig_core PRIVATE -Wall -Wextra -Wpedantic -Werror)

add_executable(firmware_tests test_main.cpp test_cycle.cpp test_link.cpp test_motion.cpp test_vacuum.cpp test_telemetry.cpp)
target_compile_options(firmware_tests PRIVATE -Wall -Wextra)
target_link_libraries(firmware_tests jamrig_core GTest::gtest)

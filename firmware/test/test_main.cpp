// The native test runner's entry point, shared by PlatformIO's googletest runner ([env:native]) and the CMake
// build of `make firmware-test`: PlatformIO links no gtest_main, so the test application brings its own main().
#include <gtest/gtest.h>

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

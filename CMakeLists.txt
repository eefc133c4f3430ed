cmake_minimum_required(VERSION 3.18)
if(DEFINED SKBUILD_PROJECT_NAME)
  project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES CXX)
else()
  project(handtrack VERSION 0.1.0 LANGUAGES CXX)
endif()

set(CMAKE_CXX_STANDARD 17) # OpenCV 4.6 headers warn under C++20
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(HANDTRACK_BUILD_TESTS "Build the C++ test executable (GoogleTest)" ON)
option(HANDTRACK_BUILD_PYTHON "Build the pybind11 extension handtrack._core" ON)
option(HANDTRACK_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

find_package(Eigen3 3.3 REQUIRED CONFIG)
# Debian's flann.pc drags in hdf5 and MPI: use the CMake config, which needs lz4.
find_package(flann REQUIRED CONFIG)
find_package(OpenCV REQUIRED COMPONENTS core imgproc video)
find_package(OpenMP REQUIRED COMPONENTS CXX)

if(HANDTRACK_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- core library: everything the bindings and the C++ tests share ----
file(GLOB HANDTRACK_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/*.cpp)
add_library(handtrack_core STATIC ${HANDTRACK_CORE_SOURCES})
target_include_directories(handtrack_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
target_link_libraries(handtrack_core PUBLIC Eigen3::Eigen flann::flann_cpp ${OpenCV_LIBS}
                                            OpenMP::OpenMP_CXX)
target_include_directories(handtrack_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_options(handtrack_core PRIVATE -Wall -Wextra -Wpedantic -Wshadow)

# ---- Python extension ----
if(HANDTRACK_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB HANDTRACK_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/bindings/*.cpp)
  pybind11_add_module(_core ${HANDTRACK_BINDING_SOURCES})
  target_link_libraries(_core PRIVATE handtrack_core)
  install(TARGETS _core DESTINATION handtrack)
endif()

# ---- C++ tests ----
if(HANDTRACK_BUILD_TESTS)
  include(CTest)
  find_package(GTest REQUIRED)
  file(GLOB HANDTRACK_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/cpp/*.cpp)
  add_executable(handtrack_tests ${HANDTRACK_TEST_SOURCES})
  target_link_libraries(handtrack_tests PRIVATE handtrack_core GTest::gtest GTest::gtest_main)
  target_compile_options(handtrack_tests PRIVATE -Wall -Wextra -Wpedantic -Wshadow)
  target_compile_definitions(handtrack_tests PRIVATE
    HANDTRACK_SHARED_DATA="${CMAKE_CURRENT_SOURCE_DIR}/../shared/data")
  include(GoogleTest)
  gtest_discover_tests(handtrack_tests DISCOVERY_TIMEOUT 60)
endif()

# tendon: plays captured human motion on servo puppets and animatronic rigs.
#
# Layout: one object library per module (src/<module>/*.c, globbed), so a
# module's tests build only what they need; libtendon (static and shared) and
# the `tendon` program are assembled from all of them. Tests are
# tests/<module>/test_*.c, fuzz targets fuzz/fuzz_*.c, benchmarks bench/bench_*.c;
# each is picked up by name, so adding one needs no edit here.
cmake_minimum_required(VERSION 3.25)
project(tendon VERSION 0.1.0 LANGUAGES C)

set(CMAKE_C_STANDARD 17)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(TN_WERROR "Treat warnings as errors" OFF)
option(TN_ASAN "Build with AddressSanitizer" OFF)
option(TN_UBSAN "Build with UndefinedBehaviorSanitizer" OFF)
option(TN_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(TN_TESTS "Build the test suite" ON)
option(TN_BENCH "Build the benchmarks" ON)
set(TN_MOCAP_DIR "${CMAKE_SOURCE_DIR}/../shared/data/mocap" CACHE PATH
    "Folder of the shared mocap files (read in place; tests skip when absent)")

include(GNUInstallDirs)
include(CheckSymbolExists)
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
pkg_check_modules(FYAML IMPORTED_TARGET libfyaml)
pkg_check_modules(LIBUSB IMPORTED_TARGET libusb-1.0)
pkg_check_modules(HIDAPI IMPORTED_TARGET hidapi-hidraw)
pkg_check_modules(MODBUS IMPORTED_TARGET libmodbus)
pkg_check_modules(CMOCKA IMPORTED_TARGET cmocka)

set(TN_WARNINGS -Wall -Wextra -Wshadow -Wformat=2 -Wswitch-enum -Wdouble-promotion
    -Wstrict-prototypes -Wmissing-prototypes -Wno-unused-parameter)
if(TN_WERROR)
  list(APPEND TN_WARNINGS -Werror)
endif()
set(TN_SAN_FLAGS "")
if(TN_ASAN)
  list(APPEND TN_SAN_FLAGS -fsanitize=address -fno-omit-frame-pointer)
endif()
if(TN_UBSAN)
  list(APPEND TN_SAN_FLAGS -fsanitize=undefined -fno-sanitize-recover=undefined)
endif()
if(TN_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "TN_FUZZ needs clang: configure with -DCMAKE_C_COMPILER=clang")
  endif()
  list(APPEND TN_SAN_FLAGS -fsanitize=fuzzer-no-link)
endif()
add_compile_options(${TN_WARNINGS} ${TN_SAN_FLAGS})
add_link_options(${TN_SAN_FLAGS})
add_compile_definitions(_POSIX_C_SOURCE=200809L _DEFAULT_SOURCE)

# --- modules -------------------------------------------------------------
# Dependencies follow ARCHITECTURE.md: core <- motion; core <- hw; core (+hw
# config headers) <- sim; core, motion, hw <- rig; everything <- cli.
set(TN_MODULES core motion hw sim rig)
set(TN_DEPS_core "")
set(TN_DEPS_motion core)
set(TN_DEPS_hw core)
set(TN_DEPS_sim core)
set(TN_DEPS_rig core motion hw)
set(TN_ALL_OBJECTS "")
foreach(mod IN LISTS TN_MODULES)
  file(GLOB TN_SRC_${mod} CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/src/${mod}/*.c")
  if(NOT TN_SRC_${mod})
    continue()
  endif()
  add_library(tn_${mod} OBJECT ${TN_SRC_${mod}})
  target_include_directories(tn_${mod} PUBLIC
      $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/src>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/tendon>)
  list(APPEND TN_ALL_OBJECTS $<TARGET_OBJECTS:tn_${mod}>)
  set(TN_HAVE_${mod} ON)
endforeach()

# Third-party libraries used by modules. Each is optional at configure time so
# the core still builds on a machine that lacks one; setup.sh installs them all.
set(TN_EXTERNAL_LIBS m Threads::Threads)
if(TARGET tn_hw)
  if(LIBUSB_FOUND)
    target_link_libraries(tn_hw PUBLIC PkgConfig::LIBUSB)
    target_compile_definitions(tn_hw PUBLIC TN_HAVE_LIBUSB=1)
    list(APPEND TN_EXTERNAL_LIBS PkgConfig::LIBUSB)
  endif()
  if(HIDAPI_FOUND)
    target_link_libraries(tn_hw PUBLIC PkgConfig::HIDAPI)
    target_compile_definitions(tn_hw PUBLIC TN_HAVE_HIDAPI=1)
    list(APPEND TN_EXTERNAL_LIBS PkgConfig::HIDAPI)
  endif()
  if(MODBUS_FOUND)
    target_link_libraries(tn_hw PUBLIC PkgConfig::MODBUS)
    target_compile_definitions(tn_hw PUBLIC TN_HAVE_LIBMODBUS=1)
    list(APPEND TN_EXTERNAL_LIBS PkgConfig::MODBUS)
  endif()
endif()
if(TARGET tn_rig)
  if(NOT FYAML_FOUND)
    message(FATAL_ERROR "libfyaml not found: run ./setup.sh (it installs libfyaml-dev)")
  endif()
  target_link_libraries(tn_rig PUBLIC PkgConfig::FYAML)
  list(APPEND TN_EXTERNAL_LIBS PkgConfig::FYAML)
endif()
foreach(mod IN LISTS TN_MODULES)
  if(TARGET tn_${mod})
    foreach(dep IN LISTS TN_DEPS_${mod})
      if(TARGET tn_${dep})
        target_link_libraries(tn_${mod} PUBLIC tn_${dep})
      endif()
    endforeach()
  endif()
endforeach()

add_library(tendon_static STATIC ${TN_ALL_OBJECTS})
add_library(tendon_shared SHARED ${TN_ALL_OBJECTS})
foreach(t tendon_static tendon_shared)
  set_target_properties(${t} PROPERTIES OUTPUT_NAME tendon)
  target_include_directories(${t} PUBLIC
      $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/src>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/tendon>)
  target_link_libraries(${t} PUBLIC ${TN_EXTERNAL_LIBS})
endforeach()
set_target_properties(tendon_shared PROPERTIES VERSION ${PROJECT_VERSION}
    SOVERSION ${PROJECT_VERSION_MAJOR})

file(GLOB TN_SRC_cli CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/src/cli/*.c")
add_executable(tendon ${TN_SRC_cli})
target_include_directories(tendon PRIVATE ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(tendon PRIVATE tendon_static)
target_compile_definitions(tendon PRIVATE
    TN_INSTALLED_SKELETONS="${CMAKE_INSTALL_FULL_DATADIR}/tendon/config/skeletons"
    TN_SOURCE_SKELETONS="${CMAKE_SOURCE_DIR}/config/skeletons")

# --- the bundled demo clip, written by the project's own generator --------
add_executable(tn_gen_clip tools/gen_clip.c)
target_link_libraries(tn_gen_clip PRIVATE m)
set(TN_DEMO_CLIP "${CMAKE_BINARY_DIR}/clips/wave.bvh")
add_custom_command(OUTPUT ${TN_DEMO_CLIP}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/clips
  COMMAND tn_gen_clip ${TN_DEMO_CLIP}
  DEPENDS tn_gen_clip COMMENT "Generating demo clip clips/wave.bvh")
add_custom_target(demo_clip ALL DEPENDS ${TN_DEMO_CLIP})

# --- tests ----------------------------------------------------------------
if(TN_TESTS)
  enable_testing()
  if(NOT CMOCKA_FOUND)
    message(FATAL_ERROR "cmocka not found: run ./setup.sh (it installs libcmocka-dev)")
  endif()
  add_library(tn_testutil STATIC tests/common/testutil.c)
  target_include_directories(tn_testutil PUBLIC ${CMAKE_SOURCE_DIR}/tests/common)
  target_include_directories(tn_testutil PUBLIC ${CMAKE_SOURCE_DIR}/src)
  target_link_libraries(tn_testutil PUBLIC PkgConfig::CMOCKA m)
  target_compile_definitions(tn_testutil PRIVATE
      TN_MOCAP_DIR_DEFAULT="${TN_MOCAP_DIR}"
      TN_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
      TN_BINARY_DIR="${CMAKE_BINARY_DIR}"
      TN_TENDON_BIN="$<TARGET_FILE:tendon>")
  foreach(mod IN LISTS TN_MODULES ITEMS cli)
    file(GLOB tests CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/tests/${mod}/test_*.c")
    foreach(src IN LISTS tests)
      get_filename_component(name ${src} NAME_WE)
      add_executable(${name} ${src})
      if(mod STREQUAL "cli")
        target_link_libraries(${name} PRIVATE tn_testutil tendon_static)
        add_dependencies(${name} tendon demo_clip)
      else()
        # Object libraries pass on their objects only to direct dependents,
        # so a module's tests link the module and each module it may use.
        set(objs tn_${mod})
        foreach(dep IN LISTS TN_DEPS_${mod})
          if(TARGET tn_${dep})
            list(APPEND objs tn_${dep})
          endif()
        endforeach()
        target_link_libraries(${name} PRIVATE tn_testutil ${objs} ${TN_EXTERNAL_LIBS})
      endif()
      target_compile_definitions(${name} PRIVATE
          TN_TENDON_BIN="$<TARGET_FILE:tendon>" TN_DEMO_CLIP="${TN_DEMO_CLIP}")
      add_test(NAME ${mod}.${name} COMMAND ${name})
      # The play tests stream in real time (several minutes of playing).
      set_tests_properties(${mod}.${name} PROPERTIES TIMEOUT 900 LABELS ${mod}
          ENVIRONMENT "TN_SOURCE_DIR=${CMAKE_SOURCE_DIR};TN_BINARY_DIR=${CMAKE_BINARY_DIR}")
    endforeach()
  endforeach()
  # Tests of code that lives in src/cli/ but is not part of libtendon (the
  # virtual-time bridge joins hw/ and sim/, which only cli/ may do) compile
  # those cli sources in.
  if(TARGET test_vsim)
    target_sources(test_vsim PRIVATE ${CMAKE_SOURCE_DIR}/src/cli/cli_vsim.c)
  endif()
  # The fault matrix builds its emulators and streams from the rigs as
  # `play --sim --fast` does: the virtual-time bridge, the rig-to-emulator
  # config and the rig-to-stream conversions.
  if(TARGET test_fault_matrix)
    target_sources(test_fault_matrix PRIVATE
        ${CMAKE_SOURCE_DIR}/src/cli/cli_vsim.c ${CMAKE_SOURCE_DIR}/src/cli/cli_sim.c
        ${CMAKE_SOURCE_DIR}/src/cli/cli_stream.c)
  endif()
endif()

# --- tests against a real Linux kernel in a qemu guest (USB) ---------------
# The build machines' kernel has no USB; tests/vm/run.sh boots Debian's
# kernel under qemu with these programs (see ../shared/notes/kernel-vm.md).
# Not with sanitizers or fuzzing: the guest runs plain builds only.
if(TN_TESTS AND LIBUSB_FOUND AND NOT TN_ASAN AND NOT TN_UBSAN AND NOT TN_FUZZ)
  add_executable(maestro_gadget tests/vm/maestro_gadget.c)
  target_link_options(maestro_gadget PRIVATE -static)
  add_executable(usb_client tests/vm/usb_client.c)
  target_link_libraries(usb_client PRIVATE tendon_static)
  add_test(NAME vm.usb COMMAND ${CMAKE_SOURCE_DIR}/tests/vm/run.sh ${CMAKE_BINARY_DIR})
  set_tests_properties(vm.usb PROPERTIES TIMEOUT 400 SKIP_RETURN_CODE 77 LABELS vm
      RUN_SERIAL ON)
endif()

# --- fuzz targets: libFuzzer binaries with TN_FUZZ, corpus replay always ---
file(GLOB TN_FUZZ_SRC CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/fuzz/fuzz_*.c")
foreach(src IN LISTS TN_FUZZ_SRC)
  get_filename_component(name ${src} NAME_WE)
  string(REPLACE "fuzz_" "" short ${name})
  add_executable(replay_${short} ${src} fuzz/replay_main.c)
  target_link_libraries(replay_${short} PRIVATE tendon_static)
  if(TN_TESTS)
    add_test(NAME fuzz.replay_${short}
             COMMAND replay_${short} ${CMAKE_SOURCE_DIR}/fuzz/corpus/${short})
    set_tests_properties(fuzz.replay_${short} PROPERTIES TIMEOUT 300 LABELS fuzz)
  endif()
  if(TN_FUZZ)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE tendon_static)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()

# --- benchmarks (run by hand: ./setup.sh bench) ---------------------------
if(TN_BENCH)
  file(GLOB TN_BENCH_SRC CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/bench/bench_*.c")
  foreach(src IN LISTS TN_BENCH_SRC)
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE tendon_static)
    target_compile_definitions(${name} PRIVATE TN_MOCAP_DIR_DEFAULT="${TN_MOCAP_DIR}")
  endforeach()
endif()

# --- install ---------------------------------------------------------------
install(TARGETS tendon RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS tendon_static tendon_shared EXPORT tendonTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
foreach(mod IN LISTS TN_MODULES)
  install(DIRECTORY src/${mod}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/tendon/${mod}
          FILES_MATCHING PATTERN "*.h")
endforeach()
install(DIRECTORY config/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tendon/config)
configure_file(cmake/tendon.pc.in ${CMAKE_BINARY_DIR}/tendon.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/tendon.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/tendonConfig.cmake.in
    ${CMAKE_BINARY_DIR}/tendonConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tendon)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/tendonConfigVersion.cmake
    COMPATIBILITY SameMajorVersion)
install(EXPORT tendonTargets NAMESPACE tendon:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tendon)
install(FILES ${CMAKE_BINARY_DIR}/tendonConfig.cmake ${CMAKE_BINARY_DIR}/tendonConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tendon)

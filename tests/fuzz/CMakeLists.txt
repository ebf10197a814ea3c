# libFuzzer targets for the parsers of outside input at the server's edge (-DPAINTBRUSH_FUZZ=ON,
# clang only, in a build directory of its own; scripts/fuzz.sh builds and runs them). The edge's
# cost model (server/admission.cc) is compiled in directly: the server library would pull in the
# map and DDS, which these targets do not need.
foreach(target fuzz_frame fuzz_command fuzz_class_name fuzz_options)
  add_executable(${target} ${target}.cc ${CMAKE_SOURCE_DIR}/server/admission.cc)
  target_link_libraries(${target} PRIVATE paintbrush::semantics paintbrush::common)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()

# libFuzzer targets for the parsers of outside input (-DPAINTBRUSH_FUZZ=ON, clang only, in a build
# directory of its own; scripts/fuzz.sh builds and runs them). The edge's cost model
# (server/admission.cc) is compiled into the targets that need no more of the server; the ones
# that go into the map link the server library.
foreach(target fuzz_frame fuzz_command fuzz_class_name fuzz_options)
  add_executable(${target} ${target}.cc ${CMAKE_SOURCE_DIR}/server/admission.cc)
  target_link_libraries(${target} PRIVATE paintbrush::semantics paintbrush::common)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()

# The map library instantiates TBB's templates (through OpenVDB), which UBSan reports: see the list.
target_compile_options(paintbrush_map PRIVATE
  -fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/third_party_ignorelist.txt)

# Envelopes and every message the server reads, through its validation into a small map.
foreach(target fuzz_server fuzz_envelope)
  add_executable(${target} ${target}.cc)
  target_link_libraries(${target} PRIVATE paintbrush::server)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()

# Recordings read by the client: VLP-16 captures, dataset manifests.
foreach(target fuzz_pcap fuzz_manifest)
  add_executable(${target} ${target}.cc)
  target_link_libraries(${target} PRIVATE paintbrush::datasets)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()

# Writes the seed corpora of fuzz_server, fuzz_envelope and fuzz_pcap from real messages
# (tests/fuzz/corpus/ holds its output).
add_executable(fuzz_seed_corpus make_seed_corpus.cc)
target_link_libraries(fuzz_seed_corpus PRIVATE paintbrush::server paintbrush::datasets)

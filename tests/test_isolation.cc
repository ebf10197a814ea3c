// Linked into every test binary: keeps this build's tests apart from another checkout's tests
// running at the same time on one machine.
//  * DDS: the participants of the tests (and of the server and client processes they start, which
//    inherit the environment) get a discovery tag of their own, read by
//    deploy/cyclonedds-loopback.xml as ${PAINTBRUSH_DDS_TAG}, so that tests on the same domain ids
//    never see each other's participants.
//  * Files: ::testing::TempDir() (logs, configs, statistics of the loopback tests) becomes a
//    folder of this build's under the system temp dir, through TEST_TMPDIR.
// Values already set by the caller are kept.
#include <sys/stat.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

namespace {

const bool kIsolated = [] {
  // FNV-1a of the build folder: the same for every test of one build, different across builds.
  uint64_t hash = 1469598103934665603ull;
  for (const char c : std::string_view(PAINTBRUSH_BINARY_DIR)) {
    hash = (hash ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  }
  char tag[32];
  std::snprintf(tag, sizeof(tag), "pb-test-%016llx", static_cast<unsigned long long>(hash));
  const char* tmp = std::getenv("TMPDIR");
  const std::string folder = std::string(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp") + "/" + tag;
  ::mkdir(folder.c_str(), 0700);  // an existing folder is fine
  return setenv("PAINTBRUSH_DDS_TAG", tag, /*overwrite=*/0) == 0 &&
         setenv("TEST_TMPDIR", (folder + "/").c_str(), /*overwrite=*/0) == 0;
}();

}  // namespace

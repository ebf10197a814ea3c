// The identity attacks of docs/security.md against a real paintbrush-server process on loopback:
// another DDS participant using a client's ids, a session squatter, a pose-only member switching
// the mode, forged server statuses, views and statistics, and with DDS Security a client of
// another CA and a viewer identity publishing frames.
#pragma once

#include "common/status.h"
#include "tests/bench/suite.h"

namespace paintbrush::bench {

// Runs every attack once against a server on DDS domain `domain` (and, when openssl is there, a
// secured one on the same domain after it). Metrics: impersonation_attempts and
// impersonation_accepted (attacks that changed anything; must be 0), impersonations_refused
// (the server's count), forged_ignored (the client's), implicit_members_displaced,
// unauthorised_attempts and unauthorised_accepted (with security; must be 0; NaN without
// openssl).
Result<Metrics> RunImpersonationAttacks(int domain);

// paintbrush-eval --suite impersonation (until the reliability suite reports these figures).
Suite ImpersonationEvalSuite();

}  // namespace paintbrush::bench

// The measured part of a paintbrush-load run and its report: the clients' tally over the run, the
// server's statistics before and after, and the server process's CPU time and memory.
#pragma once

#include <sys/types.h>

#include <string>

#include "common/status.h"
#include "common/transport/remote_map_service.h"
#include "proto/load_options.pb.h"
#include "tests/load/load_clients.h"

namespace paintbrush::load {

// Opens the tally for options.duration_s, prints a progress line on stderr every
// progress_every_s, closes it and returns the report: one JSON object on one line. `probe` reads
// the server's statistics; `server_pid` is the server process (its /proc entry). NOT thread safe.
Result<std::string> RunMeasured(const proto::LoadOptions& options, LoadTally& tally,
                                pid_t server_pid, RemoteMapService& probe);

}  // namespace paintbrush::load

// Conversion of encoded blocks to and from the wire message proto::MapBlock (the edge).
#pragma once

#include <string>

#include "proto/map_block.pb.h"
#include "server/mesh/mesh_streamer.h"

namespace paintbrush::mesh {

proto::MapBlock BlockToProto(const EncodedBlock& block);
EncodedBlock BlockFromProto(const proto::MapBlock& message);
// The envelope's client_id of a block's DDS instance ("block/x/y/z"): one instance per block.
std::string BlockInstanceId(const Eigen::Vector3i& block);

}  // namespace paintbrush::mesh

// Shared pieces of the simulator's dataset folders (rig datasets, LiDAR datasets): vectors in
// repeated fields, the world's class and object tables as SimClass / SimObject, creating a fresh
// dataset folder, and writing a manifest atomically. Thread safe (pure functions).
#pragma once

#include <google/protobuf/message.h>
#include <google/protobuf/repeated_field.h>
#include <Eigen/Core>
#include <initializer_list>
#include <string>

#include "client/sim/world.h"
#include "common/status.h"
#include "proto/sim_dataset.pb.h"

namespace paintbrush::client::sim {

void PutVector(const Eigen::Ref<const Eigen::VectorXd>& v,
               google::protobuf::RepeatedField<double>* out);

// Exactly N values, else INVALID_ARGUMENT naming `what`.
template <int N>
Result<Eigen::Matrix<double, N, 1>> GetVector(const google::protobuf::RepeatedField<double>& in,
                                              const std::string& what) {
  if (in.size() != N) {
    return Status(StatusCode::kInvalidArgument, what + ": expected " + std::to_string(N) +
                                                    " values, got " + std::to_string(in.size()));
  }
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v[i] = in.Get(i);
  return v;
}

void ExportClasses(const World& world, google::protobuf::RepeatedPtrField<proto::SimClass>* out);
// Class, box and yaw of every WorldObject (world-specific extras are the world's to add).
void ExportObjects(const World& world, google::protobuf::RepeatedPtrField<proto::SimObject>* out);

// Creates `dir` (and parents) and `subdirs` in it. INVALID_ARGUMENT if it cannot be created or
// is not empty (datasets are never mixed).
Status CreateDatasetFolder(const std::string& dir, std::initializer_list<const char*> subdirs);

// Reads `dir`/manifest.pbtxt into `manifest`: NOT_FOUND when the folder or the file is missing,
// INVALID_ARGUMENT (naming the file and field) when it does not parse.
Status ReadManifest(const std::string& dir, google::protobuf::Message* manifest);

// Writes `message` in proto text format to `path` via a temporary file and a rename, so that a
// reader never sees half a manifest. INTERNAL on failure.
Status WriteTextAtomically(const std::string& path, const google::protobuf::Message& message);

}  // namespace paintbrush::client::sim

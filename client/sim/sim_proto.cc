#include "client/sim/sim_proto.h"

#include <filesystem>
#include <fstream>

#include "common/options.h"

namespace paintbrush::client::sim {

namespace fs = std::filesystem;

void PutVector(const Eigen::Ref<const Eigen::VectorXd>& v,
               google::protobuf::RepeatedField<double>* out) {
  for (Eigen::Index i = 0; i < v.size(); ++i) out->Add(v[i]);
}

void ExportClasses(const World& world, google::protobuf::RepeatedPtrField<proto::SimClass>* out) {
  for (const ClassInfo& c : world.classes()) {
    proto::SimClass* p = out->Add();
    p->set_id(c.id);
    p->set_name(c.name);
    for (int k = 0; k < 3; ++k) p->add_colour_bgr(c.colour_bgr[k]);
  }
}

void ExportObjects(const World& world, google::protobuf::RepeatedPtrField<proto::SimObject>* out) {
  for (const WorldObject& o : world.objects()) {
    proto::SimObject* p = out->Add();
    p->set_id(o.id);
    p->set_class_id(o.class_id);
    PutVector(o.centre_W, p->mutable_centre_w());
    PutVector(o.half_extents, p->mutable_half_extents());
    p->set_yaw(o.yaw);
  }
}

Status CreateDatasetFolder(const std::string& dir, std::initializer_list<const char*> subdirs) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return Status(StatusCode::kInvalidArgument, "cannot create " + dir + ": " + ec.message());
  if (!fs::is_empty(dir, ec)) {
    return Status(StatusCode::kInvalidArgument, dir + " is not empty: refusing to mix datasets");
  }
  for (const char* sub : subdirs) {
    fs::create_directories(dir + "/" + sub, ec);
    if (ec) return Status(StatusCode::kInvalidArgument, "cannot create " + dir + "/" + sub);
  }
  return Status::Ok();
}

Status ReadManifest(const std::string& dir, google::protobuf::Message* manifest) {
  if (!fs::is_directory(dir)) return Status(StatusCode::kNotFound, "no dataset folder " + dir);
  if (Status s = MergeOptionsFile(dir + "/manifest.pbtxt", manifest); !s.ok()) {
    if (s.code() == StatusCode::kNotFound) return s;
    return Status(StatusCode::kInvalidArgument, s.message());
  }
  return Status::Ok();
}

Status WriteTextAtomically(const std::string& path, const google::protobuf::Message& message) {
  const std::string temp = path + ".tmp";
  {
    std::ofstream file(temp, std::ios::binary | std::ios::trunc);
    file << "# " << message.GetTypeName() << " (proto/sim_dataset.proto)\n"
         << OptionsToText(message);
    if (!file.good()) return Status(StatusCode::kInternal, "cannot write " + temp);
  }
  std::error_code ec;
  fs::rename(temp, path, ec);
  if (ec) return Status(StatusCode::kInternal, "cannot rename " + temp + ": " + ec.message());
  return Status::Ok();
}

}  // namespace paintbrush::client::sim

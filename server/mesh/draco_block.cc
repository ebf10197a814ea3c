#include "server/mesh/draco_block.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

namespace paintbrush::mesh {
namespace {

// Quantisation step as a power-of-two share of a voxel: blocks start on whole voxels, so the
// lattices of neighbouring blocks coincide and a seam vertex quantises alike in both.
double QuantisationStepVoxels(const DracoOptions& options) {
  double step = 1.0;
  while (step / 2 >= options.max_vertex_error_voxels) step /= 2;
  return step;
}

template <typename T>
int AddAttribute(draco::GeometryAttribute::Type type, int components, draco::DataType data_type,
                 bool normalized, size_t count, draco::Mesh* mesh) {
  draco::GeometryAttribute attribute;
  attribute.Init(type, nullptr, static_cast<uint8_t>(components), data_type, normalized,
                 sizeof(T) * components, 0);
  return mesh->AddAttribute(attribute, true, static_cast<uint32_t>(count));
}

// A colour channel rounded to the nearest multiple of 2^(8 - bits), 255 for the top level.
uint8_t KeepColourBits(uint8_t value, int bits) {
  if (bits >= 8) return value;
  const int step = 1 << (8 - bits);
  return static_cast<uint8_t>(std::min(255, (value + step / 2) / step * step));
}

std::unique_ptr<draco::Mesh> ToDraco(const BlockMesh& in, int colour_bits) {
  auto mesh = std::make_unique<draco::Mesh>();
  const size_t n = in.vertex_count();
  mesh->set_num_points(static_cast<uint32_t>(n));
  const int position = AddAttribute<float>(draco::GeometryAttribute::POSITION, 3, draco::DT_FLOAT32,
                                           false, n, mesh.get());
  const int colour = AddAttribute<uint8_t>(draco::GeometryAttribute::COLOR, 3, draco::DT_UINT8,
                                           true, n, mesh.get());
  const int class_id = AddAttribute<uint16_t>(draco::GeometryAttribute::GENERIC, 1,
                                              draco::DT_UINT16, false, n, mesh.get());
  for (size_t i = 0; i < n; ++i) {
    const draco::AttributeValueIndex v(static_cast<uint32_t>(i));
    mesh->attribute(position)->SetAttributeValue(v, in.positions_W[i].data());
    const std::array<uint8_t, 3> rgb = {KeepColourBits(in.rgb[i][0], colour_bits),
                                        KeepColourBits(in.rgb[i][1], colour_bits),
                                        KeepColourBits(in.rgb[i][2], colour_bits)};
    mesh->attribute(colour)->SetAttributeValue(v, rgb.data());
    mesh->attribute(class_id)->SetAttributeValue(v, &in.class_id[i]);
  }
  mesh->SetNumFaces(in.face_count());
  for (size_t f = 0; f < in.face_count(); ++f) {
    draco::Mesh::Face face;
    for (int k = 0; k < 3; ++k) face[k] = draco::PointIndex(in.faces[f][k]);
    mesh->SetFace(draco::FaceIndex(static_cast<uint32_t>(f)), face);
  }
  return mesh;
}

Status Invalid(const std::string& why) {
  return {StatusCode::kInvalidArgument, "map block refused: " + why};
}

bool Inside(const Eigen::Vector3f& p, const BlockBounds& bounds, float tolerance_m) {
  return p.allFinite() && (p.array() >= bounds.min_W.array() - tolerance_m).all() &&
         (p.array() <= bounds.max_W.array() + tolerance_m).all();
}

}  // namespace

BlockBounds BoundsOfBlock(const Eigen::Vector3i& block, int block_voxels, double voxel_size_m) {
  // Vertices lie in cells from the low border sample (first voxel - 1) to the last voxel.
  const Eigen::Vector3f first = (block * block_voxels - Eigen::Vector3i::Ones()).cast<float>();
  const float voxel = static_cast<float>(voxel_size_m);
  return {first * voxel, (first + Eigen::Vector3f::Constant(block_voxels + 1.0f)) * voxel};
}

double QuantisationStepM(double voxel_size_m, const DracoOptions& options) {
  return QuantisationStepVoxels(options) * voxel_size_m;
}

Result<std::string> EncodeBlockMesh(const BlockMesh& mesh, const BlockBounds& bounds,
                                    double voxel_size_m, const DracoOptions& options) {
  if (mesh.empty()) return Status(StatusCode::kInvalidArgument, "an empty mesh has no Draco");
  std::unique_ptr<draco::Mesh> draco_mesh = ToDraco(mesh, options.colour_bits);
  const double extent = (bounds.max_W - bounds.min_W).maxCoeff();
  const double step = QuantisationStepM(voxel_size_m, options);
  int bits = 1;
  while (((1 << bits) - 1) * step < extent && bits < 30) ++bits;
  // range = step × (2^bits − 1): Draco's lattice step is exactly `step`.
  const float range = static_cast<float>(((1 << bits) - 1) * step);
  draco::Encoder encoder;
  encoder.SetSpeedOptions(options.encode_speed, options.decode_speed);
  encoder.SetAttributeExplicitQuantization(draco::GeometryAttribute::POSITION, bits, 3,
                                           bounds.min_W.data(), range);
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(*draco_mesh, &buffer);
  if (!status.ok()) {
    return Status(StatusCode::kInternal, std::string("Draco encode: ") + status.error_msg());
  }
  return std::string(buffer.data(), buffer.size());
}

Result<BlockMesh> DecodeBlockMesh(const std::string& bytes, const BlockBounds& bounds,
                                  float tolerance_m) {
  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok())
    return Invalid(std::string("not a Draco mesh: ") + decoded.status().error_msg());
  const std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
  const draco::PointAttribute* position =
      mesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  const draco::PointAttribute* colour = mesh->GetNamedAttribute(draco::GeometryAttribute::COLOR);
  const draco::PointAttribute* class_id =
      mesh->GetNamedAttribute(draco::GeometryAttribute::GENERIC);
  if (position == nullptr || colour == nullptr || class_id == nullptr ||
      position->num_components() != 3 || colour->num_components() != 3 ||
      class_id->num_components() != 1) {
    return Invalid("the Draco mesh lacks position, colour or class");
  }
  BlockMesh out;
  const uint32_t n = mesh->num_points();
  out.positions_W.resize(n);
  out.rgb.resize(n);
  out.class_id.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    const draco::PointIndex p(i);
    position->ConvertValue<float, 3>(position->mapped_index(p), out.positions_W[i].data());
    colour->ConvertValue<uint8_t, 3>(colour->mapped_index(p), out.rgb[i].data());
    class_id->ConvertValue<uint16_t, 1>(class_id->mapped_index(p), &out.class_id[i]);
    if (!Inside(out.positions_W[i], bounds, tolerance_m)) {
      return Invalid("vertex " + std::to_string(i) + " lies outside its block");
    }
  }
  out.faces.resize(mesh->num_faces());
  for (uint32_t f = 0; f < mesh->num_faces(); ++f) {
    const draco::Mesh::Face& face = mesh->face(draco::FaceIndex(f));
    for (int k = 0; k < 3; ++k) {
      if (face[k].value() >= n) return Invalid("face " + std::to_string(f) + " has a bad index");
      out.faces[f][k] = face[k].value();
    }
  }
  if (out.faces.empty()) return Invalid("the Draco mesh has no faces");
  return out;
}

}  // namespace paintbrush::mesh

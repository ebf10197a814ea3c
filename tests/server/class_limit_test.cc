// The class table is bounded: a label that would create a class past semantics.max_classes is
// refused with an error naming the limit, nothing changes, and labelling goes on for the classes
// there are. Before the limit, past 1 024 classes the CRF refused every problem and labelling
// stopped without a word.
#include <string>

#include <gtest/gtest.h>

#include "server/map_server.h"
#include "server/semantic_mapper.h"
#include "tests/server/map/fused_plane.h"

namespace paintbrush {
namespace {

using semantics::Provenance;

// Classes created by labelling strokes in empty space (no voxels, but the class is made).
int CreateEmptyClasses(SemanticMapper& mapper, int first, int count, Status* last) {
  int created = 0;
  for (int i = first; i < first + count; ++i) {
    const semantics::Stroke nowhere{
        static_cast<uint64_t>(1000 + i), {Eigen::Vector3f(50.0f, 50.0f, 50.0f)}, 0.05f};
    const auto result = mapper.ApplyStroke(nowhere, "class " + std::to_string(i));
    *last = result.status();
    if (!result.ok()) break;
    ++created;
  }
  return created;
}

TEST(ClassLimitTest, LabellingGoesOnAtTheLimitAndTheNextClassIsRefused) {
  map::testing::FusedPlane plane;
  SemanticMapperOptions options;
  options.forest.num_trees = 4;
  options.forest.max_depth = 8;
  options.trainer.run_thread = false;
  std::unique_ptr<SemanticMapper> mapper = SemanticMapper::Create(&plane.map, options).value();
  mapper->SetMode(semantics::SemanticMode::kTrain);
  // Two painted classes on the plane (left and right of it).
  const Eigen::Vector3f left(-0.5f, 0.0f, 0.0f), right(0.5f, 0.0f, 0.0f);
  const auto on_plane = [&](Eigen::Vector3f p) {
    p.z() = static_cast<float>((plane.offset - plane.n.x() * p.x() - plane.n.y() * p.y()) /
                               plane.n.z());
    return p;
  };
  ASSERT_TRUE(mapper->ApplyStroke({1, {on_plane(left)}, 0.2f}, "left").ok());
  ASSERT_TRUE(mapper->ApplyStroke({2, {on_plane(right)}, 0.2f}, "right").ok());
  // Then empty classes, far more than any limit allows.
  Status last;
  const int created = CreateEmptyClasses(*mapper, 0, 1100, &last);
  EXPECT_LT(created, 1100);
  EXPECT_EQ(last.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(last.message().find("semantics.max_classes"), std::string::npos) << last.message();
  EXPECT_EQ(static_cast<int>(mapper->classes().Classes().size()), 2 + created);
  // An existing class is still labelled.
  EXPECT_TRUE(mapper->ApplyStroke({3, {on_plane(left)}, 0.1f}, "left").ok());

  // Labelling still works at the limit: the forest learns the two painted classes and the view
  // gets predicted labels.
  while (mapper->trainer().TrainRound()) {
  }
  mapper->SetMode(semantics::SemanticMode::kTest);
  map::ViewFrustum view;
  view.camera = map::testing::Camera320();
  view.depth_m = plane.map.Raycast(view.camera, view.T_W_C, map::RaycastOptions{}).depth_m;
  const SemanticUpdateSummary summary = mapper->Update(view);
  EXPECT_GT(summary.written, 500u);
  EXPECT_GT(plane.map.CountLabels().by_provenance[static_cast<int>(Provenance::kPredicted)], 500u);
}

// At the server: the refusal names the limit, is counted per limit, and the statistics report the
// class count and the limit.
TEST(ClassLimitTest, TheServerRefusesANewClassPastTheLimitAndReportsTheCount) {
  proto::ServerOptions options = server::DefaultServerOptions();
  options.mutable_semantics()->set_max_classes(3);
  ASSERT_TRUE(server::ValidateServerOptions(options).ok());
  server::MapServer server(options);
  const server::ClientKey alice{"session-a", "alice"};
  const auto label = [&](uint64_t id, const std::string& name) {
    proto::Command stroke;
    stroke.mutable_stroke()->set_stroke_id(id);
    stroke.mutable_stroke()->set_brush_radius_m(0.05f);
    for (float v : {1.0f, 2.0f, 3.0f}) stroke.mutable_stroke()->add_points_w(v);
    EXPECT_TRUE(server.ApplyCommand(alice, stroke).ok());
    proto::Command command;
    command.mutable_label()->set_stroke_id(id);
    command.mutable_label()->set_class_name(name);
    return server.ApplyCommand(alice, command);
  };
  for (const char* name : {"road", "tree", "bin"}) EXPECT_TRUE(label(1, name).ok()) << name;
  const Status refused = label(2, "kerb");
  EXPECT_EQ(refused.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("semantics.max_classes"), std::string::npos);
  EXPECT_TRUE(label(3, "tree").ok());  // an existing class
  const proto::ServerStats stats = server.Stats();
  EXPECT_EQ(stats.classes_created(), 3u);
  EXPECT_EQ(stats.max_classes(), 3u);
  EXPECT_EQ(stats.classes_size(), 3);
  EXPECT_EQ(stats.refusals().at("semantics.max_classes"), 1u);
  EXPECT_EQ(stats.errors().at("INVALID_ARGUMENT"), 1u);
  options.mutable_semantics()->set_max_classes(1024);
  EXPECT_NE(server::ValidateServerOptions(options).message().find("max_classes"),
            std::string::npos);
}

// Unsafe class names are refused at the server saying why, counted per cause, and no status
// message echoes them as they came.
TEST(ClassLimitTest, TheServerRefusesUnsafeClassNamesAndNeverEchoesThem) {
  server::MapServer server(server::DefaultServerOptions());
  const server::ClientKey alice{"session-a", "alice"};
  proto::Command stroke;
  stroke.mutable_stroke()->set_stroke_id(1);
  stroke.mutable_stroke()->set_brush_radius_m(0.05f);
  for (float v : {1.0f, 2.0f, 3.0f}) stroke.mutable_stroke()->add_points_w(v);
  ASSERT_TRUE(server.ApplyCommand(alice, stroke).ok());
  const auto printable = [](const std::string& text) {
    for (unsigned char c : text) {
      if (c < 0x20 || c >= 0x7f) return false;
    }
    return true;
  };
  proto::Command label;
  label.mutable_label()->set_stroke_id(1);
  label.mutable_label()->set_class_name("tree\x1b[2J");  // clears a terminal
  const Status refused = server.ApplyCommand(alice, label);
  EXPECT_EQ(refused.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("control"), std::string::npos) << refused.message();
  EXPECT_TRUE(printable(refused.message())) << refused.message();
  label.mutable_label()->set_class_name("tree");
  ASSERT_TRUE(server.ApplyCommand(alice, label).ok());
  proto::Command rename;
  rename.mutable_rename()->set_from("tree");
  rename.mutable_rename()->set_to(
      "\xe2\x80\xae"
      "eert");
  EXPECT_EQ(server.ApplyCommand(alice, rename).code(), StatusCode::kInvalidArgument);
  proto::Command view;
  view.mutable_view()->set_content(proto::VIEW_CONTENT_HIGHLIGHT);
  view.mutable_view()->add_highlight_classes("x\x1b]0;owned\x07");
  const Status missing = server.ApplyCommand(alice, view);
  EXPECT_EQ(missing.code(), StatusCode::kNotFound);
  EXPECT_TRUE(printable(missing.message())) << missing.message();
  const proto::ServerStats stats = server.Stats();
  EXPECT_EQ(stats.refusals().at("semantics.class_name"), 2u);
  ASSERT_EQ(stats.classes_size(), 1);
  EXPECT_EQ(stats.classes(0).name(), "tree");
}

}  // namespace
}  // namespace paintbrush

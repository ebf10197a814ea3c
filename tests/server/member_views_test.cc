// Views per member: the highlight names which classes are in colour and changes nothing else,
// interactive highlight follows the member's laser dot from class to class and names the class,
// depth to brightness is monotone in depth within the member's range, and each member has its own
// resolution and view rate. The room's floor and wall are painted and labelled from its exact
// depth, so which pixel shows which class is known.
#include <functional>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "client/sim/room_sequence.h"
#include "common/frame_codec.h"
#include "server/map_server.h"

namespace paintbrush::server {
namespace {

bool IsFloor(uint8_t id) { return id == client::kFloor; }
bool IsWall(uint8_t id) { return id >= client::kWallMinusX && id <= client::kWallPlusY; }

bool IsGrey(const cv::Vec3b& px) { return px[0] == px[1] && px[1] == px[2]; }

struct DecodedView {
  proto::RaycastView message;
  ViewImages images;
  cv::Mat class_id;  // CV_16UC1, or empty when the view shows no labels
};

class MemberViewsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    proto::ServerOptions options = DefaultServerOptions();
    options.set_max_frames_per_s_per_client(0);
    server_ = std::make_unique<MapServer>(options);
    for (int i = 0; i < 10; ++i) {
      Result<RgbdFrame> frame = room_.Next();
      ASSERT_TRUE(frame.ok());
      ASSERT_TRUE(server_->SubmitFrame(helper_, FrameToProto(*frame, FrameEncoding{})).status.ok());
    }
    T_W_C_ = room_.trajectory().PoseAt(client::sim::RoomSequence::FrameTimeS(9));
    truth_ = room_.scene().Render(room_.camera(), T_W_C_);
    ASSERT_NO_FATAL_FAILURE(Paint(1, IsFloor, "floor", &floor_point_));
    ASSERT_NO_FATAL_FAILURE(Paint(2, IsWall, "wall", &wall_point_));
  }

  // A stroke over every third pixel of one surface kind, labelled `name`; one of its points.
  void Paint(uint64_t id, const std::function<bool(uint8_t)>& kind, const std::string& name,
             Eigen::Vector3f* a_point) {
    proto::Command stroke;
    stroke.mutable_stroke()->set_stroke_id(id);
    stroke.mutable_stroke()->set_brush_radius_m(0.3f);
    int points = 0;
    for (int v = 0; v < truth_.surface_id.rows; v += 6) {
      for (int u = 0; u < truth_.surface_id.cols; u += 6) {
        const float z = truth_.depth_m.at<float>(v, u);
        if (!kind(truth_.surface_id.at<uint8_t>(v, u)) || !(z > 0)) continue;
        const Eigen::Vector3d p = T_W_C_ * room_.camera().Unproject(u, v, z);
        for (int k = 0; k < 3; ++k) stroke.mutable_stroke()->add_points_w(static_cast<float>(p[k]));
        if (points++ == 20) *a_point = p.cast<float>();
      }
    }
    ASSERT_GT(points, 20);
    ASSERT_TRUE(server_->ApplyCommand(helper_, stroke).ok());
    proto::Command label;
    label.mutable_label()->set_stroke_id(id);
    label.mutable_label()->set_class_name(name);
    const Status labelled = server_->ApplyCommand(helper_, label);
    ASSERT_TRUE(labelled.ok()) << labelled.ToString();
  }

  Status SetView(const proto::SetView& view) {
    proto::Command c;
    *c.mutable_view() = view;
    return server_->ApplyCommand(user_, c);
  }

  DecodedView View(const std::optional<Eigen::Vector3f>& laser = std::nullopt) {
    proto::ViewRequest request;
    request.set_request_id(++request_id_);
    request.set_encoding(proto::IMAGE_RAW);
    *request.mutable_intrinsics() = CameraToProto(room_.camera());
    *request.mutable_t_w_c() = PoseToProto(T_W_C_);
    if (laser) {
      for (int k = 0; k < 3; ++k) request.add_laser_points_w((*laser)[k]);
    }
    DecodedView out;
    Result<proto::RaycastView> view = server_->RenderView(user_, request);
    EXPECT_TRUE(view.ok()) << view.status().ToString();
    if (!view.ok()) return out;
    out.message = *view;
    Result<ViewImages> images = DecodeViewImages(*view);
    EXPECT_TRUE(images.ok());
    if (images.ok()) out.images = *images;
    if (!view->class_ids().empty()) {
      out.class_id =
          cv::imdecode(std::vector<uint8_t>(view->class_ids().begin(), view->class_ids().end()),
                       cv::IMREAD_UNCHANGED);
    }
    return out;
  }

  // Counts, over the pixels of class `id`, those drawn in grey and those in colour; the laser
  // cursor's dots (drawn over any content) are left out.
  void CountGrey(const DecodedView& view, uint16_t id, int* grey, int* colour) const {
    *grey = *colour = 0;
    std::vector<Eigen::Vector2d> dots;
    for (const Eigen::Vector3f& p : {floor_point_, wall_point_}) {
      dots.push_back(room_.camera().Project(T_W_C_.inverse() * p.cast<double>()));
    }
    const auto near_dot = [&](int u, int v) {
      for (const Eigen::Vector2d& d : dots) {
        if ((d - Eigen::Vector2d(u, v)).norm() < 6.0) return true;
      }
      return false;
    };
    for (int v = 0; v < view.class_id.rows; ++v) {
      for (int u = 0; u < view.class_id.cols; ++u) {
        if (view.class_id.at<uint16_t>(v, u) != id || near_dot(u, v)) continue;
        const bool g = IsGrey(view.images.shaded_bgr.at<cv::Vec3b>(v, u));
        *grey += g;
        *colour += !g;
      }
    }
  }

  client::sim::RoomSequence room_{client::sim::RoomCamera(160, 120, 130), 3};
  std::unique_ptr<MapServer> server_;
  Eigen::Isometry3d T_W_C_;
  client::RoomRender truth_;
  Eigen::Vector3f floor_point_, wall_point_;
  uint64_t request_id_ = 0;
  const ClientKey helper_{"room", "helper"};
  const ClientKey user_{"room-user", "user"};
};

TEST_F(MemberViewsTest, HighlightChangesOnlyTheClassesItNames) {
  proto::SetView floor;
  floor.set_content(proto::VIEW_CONTENT_HIGHLIGHT);
  floor.add_highlight_classes("floor");
  ASSERT_TRUE(SetView(floor).ok());
  const DecodedView a = View();
  proto::SetView wall = floor;
  wall.set_highlight_classes(0, "wall");
  ASSERT_TRUE(SetView(wall).ok());
  const DecodedView b = View();
  ASSERT_EQ(a.class_id.size(), b.class_id.size());

  int grey = 0, colour = 0;
  CountGrey(a, 1, &grey, &colour);
  EXPECT_GT(colour, 100);
  EXPECT_EQ(grey, 0);
  CountGrey(a, 2, &grey, &colour);
  EXPECT_GT(grey, 100);
  EXPECT_EQ(colour, 0);
  CountGrey(b, 1, &grey, &colour);
  EXPECT_EQ(colour, 0);
  CountGrey(b, 2, &grey, &colour);
  EXPECT_EQ(grey, 0);
  EXPECT_GT(colour, 100);
  // Every pixel of neither class is the same in both views.
  int others = 0, differ = 0;
  for (int v = 0; v < a.class_id.rows; ++v) {
    for (int u = 0; u < a.class_id.cols; ++u) {
      if (a.class_id.at<uint16_t>(v, u) != 0) continue;
      ++others;
      differ += a.images.shaded_bgr.at<cv::Vec3b>(v, u) != b.images.shaded_bgr.at<cv::Vec3b>(v, u);
    }
  }
  EXPECT_GT(others, 0);
  EXPECT_EQ(differ, 0);
  // The view says what it is: content, the pose it was rendered at, the map version.
  EXPECT_EQ(b.message.content(), proto::VIEW_CONTENT_HIGHLIGHT);
  EXPECT_EQ(b.message.map_revision(), 10u);
  Result<Eigen::Isometry3d> pose = PoseFromProto(b.message.t_w_c());
  ASSERT_TRUE(pose.ok());
  EXPECT_TRUE(pose->isApprox(T_W_C_, 1e-9));
}

TEST_F(MemberViewsTest, InteractiveHighlightFollowsTheLaserDot) {
  proto::SetView interactive;
  interactive.set_content(proto::VIEW_CONTENT_HIGHLIGHT);
  interactive.set_highlight_at_laser(true);
  ASSERT_TRUE(SetView(interactive).ok());
  int grey = 0, colour = 0;

  const DecodedView on_floor = View(floor_point_);
  EXPECT_EQ(on_floor.message.pointed_class(), "floor");
  EXPECT_EQ(on_floor.message.pointed_class_id(), 1u);
  CountGrey(on_floor, 1, &grey, &colour);
  EXPECT_GT(colour, 100);
  CountGrey(on_floor, 2, &grey, &colour);
  EXPECT_EQ(colour, 0);

  const DecodedView on_wall = View(wall_point_);
  EXPECT_EQ(on_wall.message.pointed_class(), "wall");
  CountGrey(on_wall, 1, &grey, &colour);
  EXPECT_EQ(colour, 0);
  CountGrey(on_wall, 2, &grey, &colour);
  EXPECT_GT(colour, 100);

  // A dot on nothing labelled highlights nothing.
  const DecodedView nowhere = View(Eigen::Vector3f(50, 50, 50));
  EXPECT_EQ(nowhere.message.pointed_class(), "");
  CountGrey(nowhere, 1, &grey, &colour);
  EXPECT_EQ(colour, 0);
  CountGrey(nowhere, 2, &grey, &colour);
  EXPECT_EQ(colour, 0);
}

TEST_F(MemberViewsTest, DepthToBrightnessIsMonotoneInDepthWithinTheMembersRange) {
  proto::SetView depth;
  depth.set_content(proto::VIEW_CONTENT_DEPTH_BRIGHTNESS);
  depth.set_near_m(1.0f);
  depth.set_far_m(4.0f);
  ASSERT_TRUE(SetView(depth).ok());
  const DecodedView view = View();
  std::vector<std::pair<float, int>> by_depth;  // (depth, brightness) of every surface pixel
  int nearer = 0, farther = 0;
  for (int v = 0; v < view.images.depth_m.rows; ++v) {
    for (int u = 0; u < view.images.depth_m.cols; ++u) {
      const float z = view.images.depth_m.at<float>(v, u);
      const cv::Vec3b px = view.images.shaded_bgr.at<cv::Vec3b>(v, u);
      if (!(z > 0)) {
        EXPECT_EQ(px, cv::Vec3b(0, 0, 0));
        continue;
      }
      ASSERT_TRUE(IsGrey(px));
      by_depth.emplace_back(z, px[0]);
      nearer += z <= 1.0f;
      farther += z >= 4.0f;
      if (z <= 1.0f) {
        EXPECT_EQ(px[0], 255);
      }
      if (z >= 4.0f) {
        EXPECT_NEAR(px[0], 255 * kFarBrightness, 1.0);
      }
    }
  }
  ASSERT_GT(by_depth.size(), 1000u);
  std::sort(by_depth.begin(), by_depth.end());
  for (size_t i = 1; i < by_depth.size(); ++i) {
    ASSERT_LE(by_depth[i].second, by_depth[i - 1].second) << "at depth " << by_depth[i].first;
  }
  EXPECT_GT(by_depth.front().second - by_depth.back().second, 60);
  RecordProperty("pixels_nearer_than_near", nearer);
  RecordProperty("pixels_beyond_far", farther);

  // A range the member cannot mean is refused and changes nothing.
  depth.set_near_m(5.0f);
  EXPECT_EQ(SetView(depth).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(View().images.shaded_bgr.at<cv::Vec3b>(60, 80),
            view.images.shaded_bgr.at<cv::Vec3b>(60, 80));
}

TEST_F(MemberViewsTest, HighlightWithDepthDimsTheHighlightViewByDepth) {
  proto::SetView highlight;
  highlight.set_content(proto::VIEW_CONTENT_HIGHLIGHT);
  highlight.add_highlight_classes("floor");
  ASSERT_TRUE(SetView(highlight).ok());
  const DecodedView plain = View();
  highlight.set_content(proto::VIEW_CONTENT_HIGHLIGHT_DEPTH);
  highlight.set_near_m(0.5f);
  highlight.set_far_m(6.0f);
  ASSERT_TRUE(SetView(highlight).ok());
  const DecodedView dimmed = View();
  int checked = 0;
  for (int v = 0; v < plain.images.depth_m.rows; ++v) {
    for (int u = 0; u < plain.images.depth_m.cols; ++u) {
      const float b = DepthBrightness(plain.images.depth_m.at<float>(v, u), 0.5f, 6.0f);
      const cv::Vec3b p = plain.images.shaded_bgr.at<cv::Vec3b>(v, u);
      const cv::Vec3b d = dimmed.images.shaded_bgr.at<cv::Vec3b>(v, u);
      for (int c = 0; c < 3; ++c) ASSERT_NEAR(d[c], p[c] * b, 1.0) << u << "," << v;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 160 * 120);
  int grey = 0, colour = 0;
  CountGrey(dimmed, 1, &grey, &colour);
  EXPECT_GT(colour, 100);
}

TEST_F(MemberViewsTest, EachMemberHasItsOwnResolutionAndViewRate) {
  proto::SetView small;
  small.set_content(proto::VIEW_CONTENT_COLOUR);
  small.set_width(80);
  small.set_height(60);
  small.set_max_rate_hz(2);
  ASSERT_TRUE(SetView(small).ok());
  const DecodedView view = View();
  EXPECT_EQ(view.images.shaded_bgr.cols, 80);
  EXPECT_EQ(view.images.shaded_bgr.rows, 60);
  EXPECT_EQ(view.message.intrinsics().width(), 80);
  EXPECT_NEAR(view.message.intrinsics().fx(), room_.camera().fx / 2, 1e-9);
  EXPECT_GT(view.message.hit_fraction(), 0.9f);

  // Requests beyond the member's rate are refused; the helper's views are not limited by it.
  proto::ViewRequest request;
  *request.mutable_intrinsics() = CameraToProto(room_.camera());
  *request.mutable_t_w_c() = PoseToProto(T_W_C_);
  int served = 1, limited = 0;
  for (int i = 0; i < 8; ++i) {
    const StatusCode code = server_->RenderView(user_, request).status().code();
    served += code == StatusCode::kOk;
    limited += code == StatusCode::kRateLimited;
  }
  EXPECT_LE(served, 3);
  EXPECT_EQ(served + limited, 9);
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(server_->RenderView(helper_, request).ok());
  Result<proto::RaycastView> full = server_->RenderView(helper_, request);
  ASSERT_TRUE(full.ok());
  EXPECT_EQ(full->intrinsics().width(), 160);

  small.set_width(80);
  small.set_height(0);
  EXPECT_EQ(SetView(small).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace paintbrush::server

#include "client/layer_plot.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "client/sim/office_world.h"

namespace paintbrush::client {
namespace {

constexpr double kPxPerM = 40.0;
constexpr int kMarginPx = 20, kLegendPx = 40;

// The marker colours of server/view_render (BGR), so that the picture and the views agree.
cv::Scalar ClassColour(const std::string& label) {
  if (label == "person") return {255, 0, 255};
  if (label == "chair") return {0, 140, 255};
  if (label == "door") return {0, 200, 0};
  return {0, 200, 200};
}

struct Canvas {
  cv::Mat image;
  int height_px = 0;
  cv::Point ToPx(double x, double y) const {
    return {kMarginPx + static_cast<int>(std::lround(x * kPxPerM)),
            kMarginPx + static_cast<int>(std::lround((sim::OfficeLayout::kWidthM - y) * kPxPerM))};
  }
};

// Walls and tables as their footprints (boxes seen from above).
void DrawStructure(const sim::World& world, Canvas* canvas) {
  for (const sim::Primitive& p : world.primitives()) {
    const bool wall = p.class_id == sim::kOfficeWall, table = p.class_id == sim::kOfficeTable;
    if (p.shape != sim::Shape::kBox || !(wall || table)) continue;
    std::vector<cv::Point> corners;
    for (const auto& [sx, sy] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}) {
      const Eigen::Vector3d c_W =
          p.centre_W +
          p.R_W_P * Eigen::Vector3d(sx * p.half_extents.x(), sy * p.half_extents.y(), 0);
      corners.push_back(canvas->ToPx(c_W.x(), c_W.y()));
    }
    cv::fillConvexPoly(canvas->image, corners,
                       wall ? cv::Scalar(90, 90, 90) : cv::Scalar(200, 200, 200));
  }
}

// The class colour darkened, for the truth's rings.
cv::Scalar TruthColour(const std::string& label) { return 0.55 * ClassColour(label); }

// The truth: rings in the darkened class colour, a door's larger.
void DrawTruth(const sim::OfficeScene& scene, Canvas* canvas) {
  for (size_t i = 0; i < scene.world.objects().size(); ++i) {
    const sim::WorldObject& o = scene.world.objects()[i];
    Eigen::Vector2d at = o.centre_W.head<2>();
    int radius = 8;
    const char* label = "person";
    if (o.class_id == sim::kOfficeDoor) {
      at = scene.info[i].door_opening_centre_W;
      radius = 12;
      label = "door";
    } else if (o.class_id == sim::kOfficeChairStarBase || o.class_id == sim::kOfficeChairFourLegs) {
      label = "chair";
    } else if (o.class_id != sim::kOfficePerson) {
      continue;
    }
    cv::circle(canvas->image, canvas->ToPx(at.x(), at.y()), radius, TruthColour(label), 2,
               cv::LINE_AA);
  }
}

void DrawLayer(const proto::ObjectLayer& layer, Canvas* canvas) {
  for (const proto::LayerObject& o : layer.objects()) {
    if (o.position_w_size() < 2) continue;
    const cv::Point at = canvas->ToPx(o.position_w(0), o.position_w(1));
    cv::circle(canvas->image, at, 6, ClassColour(o.class_name()), cv::FILLED, cv::LINE_AA);
    if (o.velocity_w_size() == 2) {
      const cv::Point to =
          canvas->ToPx(o.position_w(0) + o.velocity_w(0), o.position_w(1) + o.velocity_w(1));
      cv::arrowedLine(canvas->image, at, to, ClassColour(o.class_name()), 2, cv::LINE_AA);
    }
  }
}

void DrawLegend(Canvas* canvas) {
  int x = kMarginPx;
  const int y = canvas->height_px - kLegendPx / 2;
  for (const char* label : {"door", "chair", "person"}) {
    cv::circle(canvas->image, {x + 8, y}, 8, TruthColour(label), 2, cv::LINE_AA);
    cv::circle(canvas->image, {x + 30, y}, 6, ClassColour(label), cv::FILLED, cv::LINE_AA);
    cv::putText(canvas->image, std::string(label) + ": truth (ring), layer (disc)", {x + 44, y + 5},
                cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0}, 1, cv::LINE_AA);
    x += 330;
  }
}

}  // namespace

std::string LayerTable(const proto::ObjectLayer& layer) {
  std::vector<const proto::LayerObject*> rows;
  std::map<std::string, int> per_class;
  for (const proto::LayerObject& o : layer.objects()) {
    rows.push_back(&o);
    ++per_class[o.class_name()];
  }
  std::sort(rows.begin(), rows.end(), [](const proto::LayerObject* a, const proto::LayerObject* b) {
    if (a->class_name() != b->class_name()) return a->class_name() < b->class_name();
    return a->id() < b->id();
  });
  std::string text = "object layer: " + std::to_string(rows.size()) + " objects";
  for (const auto& [label, count] : per_class) text += ", " + std::to_string(count) + " " + label;
  text += " (version " + std::to_string(layer.version()) + ", " +
          std::to_string(layer.detections_applied()) + " detection messages)\n";
  text += "    id  class     x (m)    y (m)  conf  hits  state\n";
  for (const proto::LayerObject* o : rows) {
    char line[160];
    const double x = o->position_w_size() > 0 ? o->position_w(0) : 0;
    const double y = o->position_w_size() > 1 ? o->position_w(1) : 0;
    std::string state = o->moving() ? "moving" : (o->occupied() ? "occupied" : "static");
    if (o->velocity_w_size() == 2) {
      char v[48];
      std::snprintf(v, sizeof(v), " v=(%.2f, %.2f) m/s", o->velocity_w(0), o->velocity_w(1));
      state += v;
    }
    std::snprintf(line, sizeof(line), "%6u  %-7s %7.2f  %7.2f  %4.2f  %4u  %s\n", o->id(),
                  o->class_name().c_str(), x, y, o->confidence(), o->hits(), state.c_str());
    text += line;
  }
  return text;
}

Status PlotOfficeLayer(uint32_t seed, const proto::ObjectLayer& layer, const std::string& path) {
  const sim::OfficeScene scene = sim::BuildOfficeScene(seed, 0);
  Canvas canvas;
  const int width = 2 * kMarginPx + static_cast<int>(sim::OfficeLayout::kLengthM * kPxPerM);
  canvas.height_px =
      2 * kMarginPx + kLegendPx + static_cast<int>(sim::OfficeLayout::kWidthM * kPxPerM);
  canvas.image = cv::Mat(canvas.height_px, width, CV_8UC3, cv::Scalar(255, 255, 255));
  DrawStructure(scene.world, &canvas);
  DrawTruth(scene, &canvas);
  DrawLayer(layer, &canvas);
  DrawLegend(&canvas);
  if (!cv::imwrite(path, canvas.image)) {
    return Status(StatusCode::kInternal, "cannot write " + path);
  }
  return Status::Ok();
}

}  // namespace paintbrush::client

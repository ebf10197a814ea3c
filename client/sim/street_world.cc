#include "client/sim/street_world.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "client/sim/seeded_random.h"
#include "client/sim/world_building.h"

namespace paintbrush::client::sim {
namespace {

using L = StreetLayout;
constexpr double kPi = std::numbers::pi;
constexpr double kStreetHalfLengthM = 75.0;
constexpr double kBuildingsHalfLengthM = 70.0;
constexpr double kBuildingDepthM = 10.0;
constexpr double kFurnitureY = 4.35;  // trees, lamps and bins line the kerb side of the pavement

class StreetBuilder {
 public:
  explicit StreetBuilder(uint32_t seed) : random_(seed, /*stream=*/11) {}

  World Build() {
    BuildGround();
    for (int side : {+1, -1}) BuildFacades(side);
    BuildBusStop();
    for (int side : {+1, -1}) {
      BuildLamps(side);
      BuildTrees(side);
      BuildBins(side);
      BuildCars(side);
    }
    Result<World> world = World::Create(StreetClasses(), kBackground, std::move(materials_),
                                        std::move(primitives_), std::move(objects_), Lighting{});
    CV_Assert(world.ok());  // the builder only makes valid primitives
    return std::move(world).value();
  }

 private:
  uint16_t AddMaterial(const Material& m) {
    materials_.push_back(m);
    return static_cast<uint16_t>(materials_.size() - 1);
  }
  void Add(Shape shape, const Eigen::Vector3d& centre, const Eigen::Vector3d& half,
           const Eigen::Matrix3d& R, uint8_t class_id, uint16_t object, uint16_t material) {
    primitives_.push_back(MakePrimitive(shape, centre, half, R, class_id, object, material));
  }
  uint16_t NewObject(uint8_t class_id, const Eigen::Vector3d& centre, const Eigen::Vector3d& half,
                     double yaw, const Eigen::Vector3d& aim, double aim_radius) {
    WorldObject o;
    o.id = static_cast<uint16_t>(objects_.size() + 1);
    o.class_id = class_id;
    o.centre_W = centre;
    o.half_extents = half;
    o.yaw = yaw;
    o.aim_W = aim;
    o.aim_radius_m = aim_radius;
    objects_.push_back(o);
    return o.id;
  }
  // Street furniture must keep clear of the walkway where it crosses the road.
  static bool NearCrossing(double x, double margin) {
    return std::abs(std::abs(x) - L::kCrossingX) < L::kCrossingHalfLengthM + margin;
  }
  bool Free(int side, double x, double half) const {
    for (const auto& [s, x0, x1] : taken_) {
      if (s == side && x + half > x0 && x - half < x1) return false;
    }
    return true;
  }
  void Take(int side, double x, double half) { taken_.push_back({side, x - half, x + half}); }

  void BuildGround() {
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    Material grass = MakeMaterial(Pattern::kGrass, {50, 105, 80}, {70, 140, 120}, 0.4f);
    Add(Shape::kPlane, {0, 0, -0.02}, {1, 1, 1}, I, kBackground, 0, AddMaterial(grass));

    Material road;
    road.pattern = Pattern::kRoad;
    road.base_bgr = {62, 64, 66};
    road.accent_bgr = {105, 108, 112};
    Add(Shape::kBox, {0, 0, -0.1}, {kStreetHalfLengthM, L::kRoadHalfWidthM, 0.1}, I, kRoad, 0,
        AddMaterial(road));

    Material zebra = road;
    zebra.pattern = Pattern::kZebra;
    zebra.scale_m = 0.5f;
    const uint16_t zebra_material = AddMaterial(zebra);
    for (int sign : {-1, 1}) {
      Add(Shape::kQuad, {sign * L::kCrossingX, 0, 0.003},
          {L::kCrossingHalfLengthM, L::kRoadHalfWidthM - 0.05, 0}, I, kCrossing, 0, zebra_material);
    }

    Material kerb = MakeMaterial(Pattern::kNoise, {150, 152, 150}, {190, 192, 195}, 0.05f);
    Material slabs = MakeMaterial(Pattern::kPavingSlabs, {135, 140, 148}, {170, 176, 182}, 0.6f);
    const uint16_t kerb_material = AddMaterial(kerb), slab_material = AddMaterial(slabs);
    const double top = L::kPavementHeightM, bottom = -0.1;
    const double zc = 0.5 * (top + bottom), hz = 0.5 * (top - bottom);
    const double kerb_y = L::kRoadHalfWidthM + 0.5 * L::kKerbWidthM;
    const double pave_in = L::kRoadHalfWidthM + L::kKerbWidthM;
    for (int side : {-1, 1}) {
      Add(Shape::kBox, {0, side * kerb_y, zc}, {kStreetHalfLengthM, 0.5 * L::kKerbWidthM, hz}, I,
          kPavement, 0, kerb_material);
      Add(Shape::kBox, {0, side * 0.5 * (pave_in + L::kFacadeY), zc},
          {kStreetHalfLengthM, 0.5 * (L::kFacadeY - pave_in), hz}, I, kPavement, 0, slab_material);
    }
  }

  // A row of buildings along one side; one plain white wall (north) and one sunlit facade
  // (south) near the middle of the walk.
  void BuildFacades(int side) {
    static const cv::Vec3b kBricks[] = {
        {50, 70, 150}, {60, 90, 165}, {70, 80, 120}, {80, 110, 175}};
    static const cv::Vec3b kPlaster[] = {
        {170, 200, 225}, {150, 185, 200}, {200, 190, 170}, {140, 170, 190}, {175, 175, 200}};
    const double special_x = side > 0 ? -12.0 : 8.0;
    double best = 1e9;
    size_t special = 0;
    struct Slot {
      double x0, x1;
    };
    std::vector<Slot> slots;
    for (double x = -kBuildingsHalfLengthM; x < kBuildingsHalfLengthM - 4;) {
      const double width = std::min(random_.Uniform(9, 16), kBuildingsHalfLengthM - x);
      slots.push_back({x, x + width});
      if (std::abs(x + 0.5 * width - special_x) < best) {
        best = std::abs(x + 0.5 * width - special_x);
        special = slots.size() - 1;
      }
      x += width + (random_.Uniform01() < 0.18 ? random_.Uniform(2.5, 5) : 0.0);  // alleys
    }
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    Material door;
    door.pattern = Pattern::kNoise;
    door.scale_m = 0.12f;
    for (size_t i = 0; i < slots.size(); ++i) {
      const double width = slots[i].x1 - slots[i].x0, xc = 0.5 * (slots[i].x0 + slots[i].x1);
      Material m;
      const float storey = static_cast<float>(random_.Uniform(3.0, 3.4));
      const int storeys = random_.UniformInt(2, 6);
      double height = storeys * storey + random_.Uniform(0.5, 1.2);
      if (random_.Uniform01() < 0.5) {
        m.pattern = Pattern::kBrick;
        m.base_bgr = kBricks[random_.UniformInt(0, 3)];
        m.accent_bgr = {175, 185, 190};
      } else {
        m.pattern = Pattern::kNoise;
        m.base_bgr = kPlaster[random_.UniformInt(0, 4)];
        m.accent_bgr = Scaled(m.base_bgr, 0.82);
        m.scale_m = 0.35f;
      }
      m.window_bay_m = static_cast<float>(random_.Uniform(2.6, 3.4));
      m.storey_m = storey;
      if (i == special && side > 0) {  // a plain white wall: nothing for stereo to match
        m = Material{};
        m.pattern = Pattern::kPlain;
        m.base_bgr = m.accent_bgr = {236, 238, 238};
        m.grain = false;
        m.hard_mask = kMaskTextureless;
        height = random_.Uniform(4.0, 5.0);
      } else if (i == special) {  // sunlit plaster: saturates at the shade exposure
        m.pattern = Pattern::kNoise;
        m.base_bgr = {190, 215, 235};
        m.accent_bgr = {170, 200, 225};
        m.window_bay_m = m.storey_m = 0;
        m.exposure = 2.3f;
        m.hard_mask = kMaskOverexposed;
      }
      const Eigen::Vector3d centre(xc, side * (L::kFacadeY + 0.5 * kBuildingDepthM), 0.5 * height);
      const Eigen::Vector3d half(0.5 * width, 0.5 * kBuildingDepthM, 0.5 * height);
      const uint16_t id = NewObject(kBuilding, centre, half, 0.0,
                                    {xc, side * L::kFacadeY, std::min(3.5, 0.5 * height)},
                                    std::min(1.5, 0.3 * width));
      Add(Shape::kBox, centre, half, I, kBuilding, id, AddMaterial(m));
      // Doors: one or two, protruding 4 cm from the facade.
      door.base_bgr = Scaled(cv::Vec3b(40, 70, 110), random_.Uniform(0.7, 1.3));
      door.accent_bgr = Scaled(door.base_bgr, 0.7);
      const uint16_t door_material = AddMaterial(door);
      const int doors = width > 12 ? 2 : 1;
      for (int d = 0; d < doors; ++d) {
        const double dx = slots[i].x0 + width * (d + 0.5) / doors + random_.Uniform(-1, 1);
        const double dw = random_.Uniform(0.5, 0.6), dh = random_.Uniform(1.1, 1.2);
        Add(Shape::kBox, {dx, side * (L::kFacadeY - 0.01), L::kPavementHeightM + dh},
            {dw, 0.03, dh}, I, kBuilding, id, door_material);
      }
    }
  }

  void BuildBusStop() {
    const int side = +1;
    double x = random_.Uniform(-25, 25);
    if (NearCrossing(x, 4)) x = 0;
    Take(side, x, 3.0);
    const double base = L::kPavementHeightM;
    const double y_front = 3.95, y_back = 5.25, y_mid = 0.5 * (y_front + y_back);
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    const uint16_t id = NewObject(kBusStop, {x, y_mid, base + 1.3}, {2.1, 0.7, 1.3}, 0.0,
                                  {x, y_back, base + 1.3}, 0.6);
    Material frame = MakeMaterial(Pattern::kNoise, {70, 75, 80}, {110, 115, 120}, 0.1f);
    frame.gloss = 1.5f;
    Material glass;
    glass.pattern = Pattern::kGlass;
    glass.base_bgr = {120, 110, 95};
    glass.accent_bgr = {200, 185, 165};
    glass.gloss = 3.0f;
    Material advert;  // the poster on the side panel
    advert.pattern = Pattern::kNoise;
    advert.base_bgr = {40, 150, 230};
    advert.accent_bgr = {170, 60, 30};
    advert.scale_m = 0.15f;
    const uint16_t fm = AddMaterial(frame), gm = AddMaterial(glass), am = AddMaterial(advert);
    Add(Shape::kBox, {x, y_mid, base + 2.5}, {2.15, 0.72, 0.05}, I, kBusStop, id, fm);  // roof
    Add(Shape::kBox, {x, y_back, base + 1.3}, {2.0, 0.015, 1.0}, I, kBusStop, id, gm);  // back
    Add(Shape::kBox, {x - 2.0, y_mid, base + 1.3}, {0.015, 0.6, 1.0}, I, kBusStop, id, am);
    for (double px : {x - 2.05, x + 2.05}) {
      for (double py : {y_front, y_back}) {
        Add(Shape::kCylinder, {px, py, base + 1.225}, {0.04, 0.04, 1.225}, I, kBusStop, id, fm);
      }
    }
    Add(Shape::kBox, {x, y_back - 0.3, base + 0.45}, {1.3, 0.2, 0.03}, I, kBusStop, id, fm);
    Add(Shape::kCylinder, {x + 2.7, y_front, base + 1.4}, {0.04, 0.04, 1.4}, I, kBusStop, id, fm);
    Add(Shape::kBox, {x + 2.7, y_front, base + 2.55}, {0.02, 0.25, 0.25}, I, kBusStop, id, am);
  }

  void BuildLamps(int side) {
    Material pole = MakeMaterial(Pattern::kNoise, {60, 65, 60}, {85, 90, 85}, 0.08f);
    pole.gloss = 1.5f;
    Material head = pole;
    head.base_bgr = {200, 215, 220};
    head.accent_bgr = {230, 240, 240};
    head.ir_emission = 0.9f;  // the lamp glows in IR: a distractor for the laser tracker
    const uint16_t pm = AddMaterial(pole), hm = AddMaterial(head);
    const double offset = random_.Uniform(0, 25);
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    for (double x = -kStreetHalfLengthM + 8 + offset; x < kStreetHalfLengthM - 8; x += 25) {
      if (NearCrossing(x, 2) || !Free(side, x, 0.5)) continue;
      Take(side, x, 0.8);
      const double y = side * 3.85, base = L::kPavementHeightM, h = 6.0;
      const uint16_t id = NewObject(kLampPost, {x, side * 3.3, base + 0.5 * h}, {0.1, 0.7, 0.5 * h},
                                    0.0, {x, y, base + 2.0}, 0.02);
      Add(Shape::kCylinder, {x, y, base + 0.5 * h}, {0.07, 0.07, 0.5 * h}, I, kLampPost, id, pm);
      Add(Shape::kBox, {x, y - side * 0.6, base + h - 0.1}, {0.04, 0.6, 0.04}, I, kLampPost, id,
          pm);
      Add(Shape::kBox, {x, y - side * 1.1, base + h - 0.2}, {0.15, 0.28, 0.07}, I, kLampPost, id,
          hm);
    }
  }

  void BuildTrees(int side) {
    Material bark;
    bark.pattern = Pattern::kBark;
    bark.base_bgr = {40, 55, 75};
    bark.accent_bgr = {75, 95, 115};
    Material leaves;
    leaves.pattern = Pattern::kLeaves;
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    for (double x = -kStreetHalfLengthM + random_.Uniform(4, 10); x < kStreetHalfLengthM - 4;
         x += random_.Uniform(11, 17)) {
      if (NearCrossing(x, 3) || !Free(side, x, 1.0)) continue;
      Take(side, x, 1.0);
      const double y = side * kFurnitureY, base = L::kPavementHeightM;
      const double trunk_r = random_.Uniform(0.12, 0.18), trunk_h = random_.Uniform(2.5, 3.2);
      const double crown_r = random_.Uniform(1.3, 1.8);
      const Eigen::Vector3d crown(x, y, base + trunk_h + 0.55 * crown_r);
      const Eigen::Vector3d second =
          crown + Eigen::Vector3d(random_.Uniform(-0.7, 0.7), -side * random_.Uniform(0, 0.5),
                                  0.5 * crown_r);
      leaves.base_bgr = {static_cast<uchar>(random_.UniformInt(25, 45)),
                         static_cast<uchar>(random_.UniformInt(80, 110)),
                         static_cast<uchar>(random_.UniformInt(40, 70))};
      leaves.accent_bgr = {70, 165, 130};
      leaves.scale_m = static_cast<float>(random_.Uniform(0.12, 0.2));
      const double top = second.z() + 0.7 * crown_r;
      const uint16_t id =
          NewObject(kTree, {x, y, 0.5 * (base + top)}, {crown_r, crown_r, 0.5 * (top - base)}, 0.0,
                    crown, 0.6 * crown_r);
      Add(Shape::kCylinder, {x, y, base + 0.5 * (trunk_h + 0.3 * crown_r)},
          {trunk_r, trunk_r, 0.5 * (trunk_h + 0.3 * crown_r)}, I, kTree, id, AddMaterial(bark));
      const uint16_t lm = AddMaterial(leaves);
      Add(Shape::kSphere, crown, Eigen::Vector3d::Constant(crown_r), I, kTree, id, lm);
      Add(Shape::kSphere, second, Eigen::Vector3d::Constant(0.7 * crown_r), I, kTree, id, lm);
    }
  }

  void BuildBins(int side) {
    static const cv::Vec3b kColours[] = {{40, 90, 40}, {30, 30, 30}, {150, 80, 30}, {40, 40, 150}};
    const int count = random_.UniformInt(3, 5);
    for (int i = 0, attempts = 0; i < count && attempts < 200; ++attempts) {
      const double x = random_.Uniform(-60, 60);
      if (NearCrossing(x, 2) || !Free(side, x, 0.5)) continue;
      Take(side, x, 0.5);
      ++i;
      Material body;
      body.pattern = Pattern::kNoise;
      body.base_bgr = kColours[random_.UniformInt(0, 3)];
      body.accent_bgr = Scaled(body.base_bgr, 1.5);
      body.scale_m = 0.06f;
      body.gloss = 1.0f;
      const uint16_t bm = AddMaterial(body);
      const double base = L::kPavementHeightM, y = side * random_.Uniform(4.5, 4.8);
      if (random_.Uniform01() < 0.5) {  // round litter bin with a lid
        const double r = 0.28, h = 0.9;
        const uint16_t id = NewObject(kBin, {x, y, base + 0.5 * (h + 0.06)},
                                      {r, r, 0.5 * (h + 0.06)}, 0, {x, y, base + 0.5 * h}, 0.12);
        const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
        Add(Shape::kCylinder, {x, y, base + 0.5 * h}, {r, r, 0.5 * h}, I, kBin, id, bm);
        Add(Shape::kCylinder, {x, y, base + h + 0.03}, {r + 0.03, r + 0.03, 0.03}, I, kBin, id, bm);
      } else {  // wheelie bin, turned a little
        const double yaw = random_.Uniform(-0.4, 0.4);
        const Eigen::Vector3d half(0.3, 0.36, 0.5);
        const uint16_t id =
            NewObject(kBin, {x, y, base + half.z()}, half, yaw, {x, y, base + half.z()}, 0.15);
        Add(Shape::kBox, {x, y, base + half.z()}, half, RotationZ(yaw), kBin, id, bm);
        Add(Shape::kBox, {x, y, base + 2 * half.z() + 0.025}, {0.33, 0.4, 0.025}, RotationZ(yaw),
            kBin, id, bm);
      }
    }
  }

  void BuildCars(int side) {
    static const cv::Vec3b kPaint[] = {{40, 40, 180}, {170, 90, 30},  {200, 200, 200},
                                       {30, 30, 30},  {40, 160, 200}, {120, 120, 125},
                                       {60, 110, 40}};
    Material glass;
    glass.pattern = Pattern::kGlass;
    glass.base_bgr = {45, 40, 35};
    glass.accent_bgr = {120, 105, 95};
    glass.gloss = 3.0f;
    Material tyre = MakeMaterial(Pattern::kNoise, {25, 25, 25}, {70, 70, 70}, 0.04f);
    const uint16_t gm = AddMaterial(glass), tm = AddMaterial(tyre);
    std::vector<double> placed;
    const int count = random_.UniformInt(3, 5);
    for (int i = 0, attempts = 0; i < count && attempts < 400; ++attempts) {
      const double x = random_.Uniform(-62, 62);
      if (NearCrossing(x, 4)) continue;
      if (std::any_of(placed.begin(), placed.end(), [&](double p) { return std::abs(p - x) < 6; }))
        continue;
      placed.push_back(x);
      ++i;
      const double yaw = (side > 0 ? kPi : 0.0) + random_.Uniform(-0.03, 0.03);
      const Eigen::Matrix3d R = RotationZ(yaw);
      const Eigen::Vector3d c(x, side * 2.5, 0.0);
      Material paint;
      paint.pattern = Pattern::kNoise;
      paint.base_bgr = kPaint[random_.UniformInt(0, 6)];
      paint.accent_bgr = Scaled(paint.base_bgr, 0.85);
      paint.scale_m = 0.3f;
      paint.gloss = 2.0f;
      const uint16_t pm = AddMaterial(paint);
      const uint16_t id = NewObject(kCar, c + Eigen::Vector3d(0, 0, 0.72), {2.15, 0.9, 0.72}, yaw,
                                    c + Eigen::Vector3d(0, -side * 0.9, 0.65), 0.45);
      Add(Shape::kBox, c + Eigen::Vector3d(0, 0, 0.63), {2.15, 0.88, 0.33}, R, kCar, id, pm);
      Add(Shape::kBox, c + R * Eigen::Vector3d(-0.2, 0, 1.2), {1.15, 0.8, 0.24}, R, kCar, id, gm);
      const Eigen::Matrix3d R_wheel =
          R * Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
      for (double wx : {-1.35, 1.35}) {
        for (double wy : {-0.8, 0.8}) {
          Add(Shape::kCylinder, c + R * Eigen::Vector3d(wx, wy, 0.32), {0.32, 0.32, 0.11}, R_wheel,
              kCar, id, tm);
        }
      }
    }
  }

  SeededRandom random_;
  std::vector<Material> materials_;
  std::vector<Primitive> primitives_;
  std::vector<WorldObject> objects_;
  std::vector<std::tuple<int, double, double>> taken_;  // (side, x0, x1) of pavement furniture
};

}  // namespace

std::vector<ClassInfo> StreetClasses() {
  return {
      {kBackground, "background", {0, 0, 0}},
      {kBuilding, "building", {0, 0, 200}},
      {kRoad, "road", {128, 64, 128}},
      {kPavement, "pavement", {232, 35, 244}},
      {kTree, "tree", {35, 142, 107}},
      {kBin, "bin", {0, 220, 220}},
      {kCrossing, "crossing", {255, 255, 255}},
      {kBusStop, "bus_stop", {230, 130, 0}},
      {kCar, "car", {142, 0, 0}},
      {kLampPost, "lamp_post", {153, 153, 153}},
  };
}

World BuildStreetWorld(uint32_t seed) { return StreetBuilder(seed).Build(); }

}  // namespace paintbrush::client::sim

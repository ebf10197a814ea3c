// Mean-field over surface voxels: strong unaries are kept; flat unaries take their neighbours'
// labels but do not cross a colour edge or a normal edge (the same setting without the edge moves
// the boundary, so it is the edge that stops it); warm starts carry marginals across problems.
#include "server/semantics/mean_field.h"

#include <random>

#include <gtest/gtest.h>

#include "server/semantics/vop_features.h"

namespace paintbrush::semantics {
namespace {

constexpr float kVoxel = 0.04f;

struct Voxel {
  VoxelKey key;
  Eigen::Vector3f rgb;
  Eigen::Vector3f normal;
};

// A problem over voxels with flat unaries (1 / k each) and no fixed labels.
MeanFieldProblem Flat(const std::vector<Voxel>& voxels, int k) {
  MeanFieldProblem problem;
  problem.num_classes = k;
  for (const Voxel& v : voxels) {
    problem.keys.push_back(v.key);
    problem.positions_W.push_back(VoxelCentre(v.key, kVoxel));
    problem.colours.push_back(RgbToLab(v.rgb));
    problem.normals_W.push_back(v.normal);
    problem.fixed_labels.push_back(kNoClass);
    for (int c = 0; c < k; ++c) problem.unaries.push_back(1.0f / k);
  }
  return problem;
}

// A floor strip, 60 × 12 voxels, red for x < 30 and blue from x = 30 when `edge`, else all red.
std::vector<Voxel> Strip(bool edge) {
  std::vector<Voxel> voxels;
  for (int y = 0; y < 12; ++y) {
    for (int x = 0; x < 60; ++x) {
      const Eigen::Vector3f rgb =
          edge && x >= 30 ? Eigen::Vector3f(0.1f, 0.2f, 0.9f) : Eigen::Vector3f(0.8f, 0.15f, 0.1f);
      voxels.push_back({{x, y, 0}, rgb, Eigen::Vector3f::UnitZ()});
    }
  }
  return voxels;
}

TEST(MeanFieldTest, StrongUnariesAreKept) {
  std::vector<Voxel> voxels;
  for (int y = 0; y < 30; ++y) {
    for (int x = 0; x < 30; ++x)
      voxels.push_back({{x, y, 0}, {0.5f, 0.5f, 0.5f}, Eigen::Vector3f::UnitZ()});
  }
  const int k = 4;
  MeanFieldProblem problem = Flat(voxels, k);
  // A random label per voxel, each with a confident posterior: the worst case for smoothing.
  std::mt19937 rng(3);
  std::vector<ClassId> truth(voxels.size());
  for (size_t i = 0; i < voxels.size(); ++i) {
    truth[i] = static_cast<ClassId>(rng() % k);
    for (int c = 0; c < k; ++c) problem.unaries[i * k + c] = c == truth[i] ? 0.997f : 0.001f;
  }
  MeanFieldCrf crf;
  ASSERT_TRUE(crf.SetProblem(problem).ok());
  crf.Iterate(10);
  EXPECT_EQ(crf.Labels(), truth);
}

TEST(MeanFieldTest, FlatUnariesTakeNeighboursLabelsButNotAcrossAColourEdge) {
  // Label 1 painted at the red end (x < 3), label 2 at x in [40, 44), well inside the blue part.
  const auto solve = [](bool edge) {
    MeanFieldProblem problem = Flat(Strip(edge), 3);
    for (size_t i = 0; i < problem.keys.size(); ++i) {
      const int x = problem.keys[i].x;
      if (x < 3) problem.fixed_labels[i] = 1;
      if (x >= 40 && x < 44) problem.fixed_labels[i] = 2;
    }
    MeanFieldCrf crf;
    EXPECT_TRUE(crf.SetProblem(problem).ok());
    crf.Iterate(60);
    return std::make_pair(problem.keys, crf.Labels());
  };
  const auto [keys, with_edge] = solve(true);
  for (size_t i = 0; i < keys.size(); ++i) {
    ASSERT_EQ(with_edge[i], keys[i].x < 30 ? 1 : 2) << "x = " << keys[i].x << " y = " << keys[i].y;
  }
  // Without the edge the fronts meet half way between the painted parts (x ≈ 21), so x = 25..29
  // go to label 2: the colour edge is what held the boundary at x = 30.
  const auto [same_keys, without_edge] = solve(false);
  for (size_t i = 0; i < same_keys.size(); ++i) {
    if (same_keys[i].x >= 25 && same_keys[i].x < 30) {
      EXPECT_EQ(without_edge[i], 2);
    }
    if (same_keys[i].x < 15) {
      EXPECT_EQ(without_edge[i], 1);
    }
  }
}

TEST(MeanFieldTest, FlatUnariesDoNotCrossANormalEdge) {
  // A grey floor (x in [0, 30), normal +z) meeting a grey wall at x = 30 (z in [1, 30), normal -x).
  const auto solve = [](bool crease) {
    std::vector<Voxel> voxels;
    const Eigen::Vector3f grey(0.5f, 0.5f, 0.5f);
    const Eigen::Vector3f wall_normal =
        crease ? Eigen::Vector3f(-1, 0, 0) : Eigen::Vector3f::UnitZ();
    for (int y = 0; y < 10; ++y) {
      for (int x = 0; x < 30; ++x) voxels.push_back({{x, y, 0}, grey, Eigen::Vector3f::UnitZ()});
      for (int z = 1; z < 30; ++z) voxels.push_back({{30, y, z}, grey, wall_normal});
    }
    MeanFieldProblem problem = Flat(voxels, 3);
    for (size_t i = 0; i < problem.keys.size(); ++i) {
      if (problem.keys[i].x < 3) problem.fixed_labels[i] = 1;  // far end of the floor
      if (problem.keys[i].z >= 12 && problem.keys[i].z < 15) problem.fixed_labels[i] = 2;  // wall
    }
    MeanFieldCrf crf;
    EXPECT_TRUE(crf.SetProblem(problem).ok());
    crf.Iterate(60);
    return std::make_pair(problem.keys, crf.Labels());
  };
  const auto [keys, labels] = solve(true);
  for (size_t i = 0; i < keys.size(); ++i) {
    ASSERT_EQ(labels[i], keys[i].z == 0 ? 1 : 2) << keys[i].x << " " << keys[i].z;
  }
  // With the wall's normal equal to the floor's, label 2 spills onto the floor near the wall.
  const auto [same_keys, no_crease] = solve(false);
  size_t spilled = 0;
  for (size_t i = 0; i < same_keys.size(); ++i) {
    spilled += same_keys[i].z == 0 && no_crease[i] == 2;
  }
  EXPECT_GT(spilled, 10u * 5);
}

TEST(MeanFieldTest, WarmStartCarriesMarginalsOfSharedVoxels) {
  std::vector<Voxel> voxels = Strip(true);
  MeanFieldProblem problem = Flat(voxels, 3);
  for (size_t i = 0; i < problem.keys.size(); ++i) {
    if (problem.keys[i].x < 3) problem.fixed_labels[i] = 1;
    if (problem.keys[i].x >= 57) problem.fixed_labels[i] = 2;
  }
  MeanFieldCrf crf;
  ASSERT_TRUE(crf.SetProblem(problem).ok());
  crf.Iterate(60);
  const std::vector<ClassId> solved = crf.Labels();
  // The next "frame": the first 20 columns fall out of view, 10 new ones come in at the far end.
  std::vector<Voxel> next;
  for (const Voxel& v : voxels) {
    if (v.key.x >= 20) next.push_back(v);
  }
  for (int y = 0; y < 12; ++y) {
    for (int x = 60; x < 70; ++x)
      next.push_back({{x, y, 0}, {0.1f, 0.2f, 0.9f}, Eigen::Vector3f::UnitZ()});
  }
  ASSERT_TRUE(crf.SetProblem(Flat(next, 3)).ok());
  EXPECT_EQ(crf.warm_started(), 40u * 12);
  const std::vector<ClassId> warm = crf.Labels();  // before any update
  for (size_t i = 0; i < next.size(); ++i) {
    if (next[i].key.x < 60) {
      EXPECT_EQ(warm[i], solved[next[i].key.y * 60 + next[i].key.x]);
    }
  }
  // A few updates keep the painted result, which the new problem no longer pins.
  crf.Iterate(3);
  const std::vector<ClassId> after = crf.Labels();
  for (size_t i = 0; i < next.size(); ++i) {
    if (next[i].key.x < 60) {
      EXPECT_EQ(after[i], next[i].key.x < 30 ? 1 : 2) << next[i].key.x;
    }
  }
}

// A voxel whose forest posterior now prefers another class (the surface was repainted) starts
// from its new unary, not from the marginal the old evidence left; unchanged voxels stay warm.
TEST(MeanFieldTest, WarmStartRestartsVoxelsWhoseEvidenceChangedClass) {
  const std::vector<Voxel> voxels = Strip(false);
  const auto confident = [&](int label_left, int label_right) {
    MeanFieldProblem problem = Flat(voxels, 3);
    for (size_t i = 0; i < problem.keys.size(); ++i) {
      const int label = problem.keys[i].x < 30 ? label_left : label_right;
      for (int c = 0; c < 3; ++c) problem.unaries[i * 3 + c] = c == label ? 0.8f : 0.1f;
    }
    return problem;
  };
  MeanFieldCrf crf;
  ASSERT_TRUE(crf.SetProblem(confident(1, 1)).ok());
  crf.Iterate(10);
  for (ClassId label : crf.Labels()) ASSERT_EQ(label, 1);
  // The right half's evidence moves to class 2; the left half's stays with class 1.
  ASSERT_TRUE(crf.SetProblem(confident(1, 2)).ok());
  EXPECT_EQ(crf.warm_started(), 30u * 12);
  const std::vector<ClassId> before_any_update = crf.Labels();
  for (size_t i = 0; i < voxels.size(); ++i) {
    EXPECT_EQ(before_any_update[i], voxels[i].key.x < 30 ? 1 : 2) << voxels[i].key.x;
  }
}

// Columns that stand for other classes (a class came into play, another left) make the same
// count of columns mean something else: the marginals start again from the unaries.
TEST(MeanFieldTest, WarmStartNeedsTheSameClassesInTheColumns) {
  MeanFieldProblem problem = Flat(Strip(false), 3);
  problem.classes = {kNoClass, 4, 9};
  MeanFieldCrf crf;
  ASSERT_TRUE(crf.SetProblem(problem).ok());
  crf.Iterate(3);
  ASSERT_TRUE(crf.SetProblem(problem).ok());
  EXPECT_EQ(crf.warm_started(), problem.keys.size());
  problem.classes = {kNoClass, 4, 12};
  ASSERT_TRUE(crf.SetProblem(problem).ok());
  EXPECT_EQ(crf.warm_started(), 0u);
}

TEST(MeanFieldTest, NeighbourGraphHoldsExactlyThePairsWithinTheRadius) {
  // Scattered points (not on a grid) with one colour and normal, so that every kernel within the
  // radius is far above the cut-off: the graph's edges are the ordered pairs within radius_m.
  MeanFieldOptions options;
  options.colour_sigma = 1000.0f;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> coordinate(0.0f, 0.6f);
  MeanFieldProblem problem;
  problem.num_classes = 3;
  for (int i = 0; i < 1500; ++i) {
    problem.keys.push_back({i, 0, 0});
    problem.positions_W.emplace_back(coordinate(rng), coordinate(rng), 0.25f * coordinate(rng));
    problem.colours.push_back(RgbToLab({0.5f, 0.5f, 0.5f}));
    problem.normals_W.push_back(Eigen::Vector3f::UnitZ());
    problem.fixed_labels.push_back(kNoClass);
    for (int c = 0; c < 3; ++c) problem.unaries.push_back(1.0f / 3);
  }
  size_t pairs = 0;
  for (size_t i = 0; i < problem.positions_W.size(); ++i) {
    for (size_t j = 0; j < problem.positions_W.size(); ++j) {
      pairs +=
          i != j && (problem.positions_W[i] - problem.positions_W[j]).norm() <= options.radius_m;
    }
  }
  MeanFieldCrf crf(options);
  ASSERT_TRUE(crf.SetProblem(problem).ok());
  ASSERT_GT(pairs, 10000u);
  EXPECT_EQ(crf.num_edges(), pairs);
}

TEST(MeanFieldTest, RejectsInconsistentProblems) {
  MeanFieldProblem problem = Flat(Strip(false), 3);
  problem.fixed_labels[4] = 3;
  MeanFieldCrf crf;
  EXPECT_EQ(crf.SetProblem(problem).code(), StatusCode::kInvalidArgument);
  problem = Flat(Strip(false), 3);
  problem.unaries.pop_back();
  EXPECT_FALSE(crf.SetProblem(problem).ok());
  problem = Flat(Strip(false), 3);
  problem.classes = {kNoClass, 4};  // a column without a class
  EXPECT_EQ(crf.SetProblem(problem).code(), StatusCode::kInvalidArgument);
  problem.classes = {4, 5, 6};  // column 0 is not kNoClass
  EXPECT_EQ(crf.SetProblem(problem).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace paintbrush::semantics

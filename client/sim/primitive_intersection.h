// Exact intersection of a ray with each shape of the simulator's World (client/sim/world.h), in
// the primitive's own frame. Header only: World's casts call these per primitive and per ray, so
// they are inlined there. Thread safe (pure functions).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "client/sim/world.h"

namespace paintbrush::client::sim {

// Each Intersect* function: when the ray o_W + t·d_W meets the primitive at t in (t_min, best->t),
// it writes t, the face, the hit point and the outward normal (primitive frame) into *best and
// returns true; otherwise it leaves *best alone. The caller records which primitive it was.

inline bool IntersectSphere(const Primitive& prim, const Eigen::Matrix3d& R_P_W,
                            const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double t_min,
                            RayHit* best) {
  const double r = prim.half_extents.x();
  const Eigen::Vector3d oc = o_W - prim.centre_W;
  const double b = d_W.dot(oc);
  if (b >= 0) return false;  // centre behind or beside the origin
  const double c = oc.squaredNorm() - r * r;
  const double disc = b * b - d_W.squaredNorm() * c;
  if (disc < 0) return false;
  const double t = c / (-b + std::sqrt(disc));  // nearer root, cancellation-free
  if (!(t > t_min && t < best->t)) return false;
  best->t = t;
  best->face = 0;
  best->p_P = R_P_W * (oc + t * d_W);
  best->normal_P = best->p_P / r;
  return true;
}

// Slab test in the box's frame; `aligned`: R_W_P is the identity, so the frame change is exact
// and the world ray's `inv_d_W` serves (both paths give the same bits).
inline bool IntersectBox(const Primitive& prim, const Eigen::Matrix3d& R_P_W, bool aligned,
                         const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W,
                         const Eigen::Vector3d& inv_d_W, double t_min, RayHit* best) {
  const Eigen::Vector3d o = aligned ? Eigen::Vector3d(o_W - prim.centre_W)
                                    : Eigen::Vector3d(R_P_W * (o_W - prim.centre_W));
  const Eigen::Vector3d d = aligned ? d_W : Eigen::Vector3d(R_P_W * d_W);
  const Eigen::Vector3d& h = prim.half_extents;
  double t_near = -std::numeric_limits<double>::infinity(),
         t_far = std::numeric_limits<double>::infinity();
  int axis = -1;
  for (int k = 0; k < 3; ++k) {
    if (d[k] == 0.0) {
      if (std::abs(o[k]) > h[k]) return false;
      continue;
    }
    const double inv = aligned ? inv_d_W[k] : 1.0 / d[k];
    double t0 = (-h[k] - o[k]) * inv, t1 = (h[k] - o[k]) * inv;
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_near) {
      t_near = t0;
      axis = k;
    }
    t_far = std::min(t_far, t1);
  }
  if (axis < 0 || t_near > t_far || !(t_near > t_min && t_near < best->t)) return false;
  best->t = t_near;
  best->face = axis * 2 + (d[axis] > 0 ? 0 : 1);
  best->p_P = o + t_near * d;
  best->normal_P = Eigen::Vector3d::Zero();
  best->normal_P[axis] = d[axis] > 0 ? -1.0 : 1.0;
  return true;
}

// The interval [*s0, *s1] of ray parameters inside the infinite cylinder x² + y² ≤ r² (frame P);
// false when the ray misses it.
inline bool InfiniteCylinderSpan(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double r,
                                 double* s0, double* s1) {
  *s0 = -std::numeric_limits<double>::infinity();
  *s1 = std::numeric_limits<double>::infinity();
  const double a = d.x() * d.x() + d.y() * d.y();
  const double c = o.x() * o.x() + o.y() * o.y() - r * r;
  if (a < 1e-300) return !(c > 0);  // parallel to the axis: inside or outside throughout
  const double b = o.x() * d.x() + o.y() * d.y();
  const double disc = b * b - a * c;
  if (disc < 0) return false;
  const double q = -b - std::copysign(std::sqrt(disc), b);  // roots q / a and c / q, stable
  double r0 = q / a, r1 = c / q;
  if (q == 0) r0 = r1 = 0;
  if (r0 > r1) std::swap(r0, r1);
  *s0 = r0;
  *s1 = r1;
  return true;
}

inline bool IntersectCylinder(const Primitive& prim, const Eigen::Matrix3d& R_P_W,
                              const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double t_min,
                              RayHit* best) {
  const Eigen::Vector3d o = R_P_W * (o_W - prim.centre_W), d = R_P_W * d_W;
  const double r = prim.half_extents.x(), hz = prim.half_extents.z();
  double s0, s1;
  if (!InfiniteCylinderSpan(o, d, r, &s0, &s1)) return false;
  // Between the caps |z| ≤ hz.
  double z0 = -std::numeric_limits<double>::infinity(),
         z1 = std::numeric_limits<double>::infinity();
  if (d.z() != 0) {
    z0 = (-hz - o.z()) / d.z();
    z1 = (hz - o.z()) / d.z();
    if (z0 > z1) std::swap(z0, z1);
  } else if (std::abs(o.z()) > hz) {
    return false;
  }
  const double t = std::max(s0, z0);
  if (t > std::min(s1, z1) || !(t > t_min && t < best->t)) return false;
  best->t = t;
  best->p_P = o + t * d;
  if (s0 >= z0) {
    best->face = 0;
    best->normal_P = Eigen::Vector3d(best->p_P.x() / r, best->p_P.y() / r, 0.0);
  } else {
    best->face = d.z() < 0 ? 1 : 2;  // top or bottom cap
    best->normal_P = Eigen::Vector3d(0, 0, d.z() < 0 ? 1.0 : -1.0);
  }
  return true;
}

// Quads and planes: the plane z = 0 of frame P, two-sided; a quad also bounds x and y.
inline bool IntersectFlat(const Primitive& prim, const Eigen::Matrix3d& R_P_W,
                          const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double t_min,
                          RayHit* best) {
  const Eigen::Vector3d o = R_P_W * (o_W - prim.centre_W), d = R_P_W * d_W;
  if (d.z() == 0) return false;
  const double t = -o.z() / d.z();
  if (!(t > t_min && t < best->t)) return false;
  const Eigen::Vector3d p = o + t * d;
  if (prim.shape == Shape::kQuad &&
      (std::abs(p.x()) > prim.half_extents.x() || std::abs(p.y()) > prim.half_extents.y())) {
    return false;
  }
  best->t = t;
  best->face = o.z() >= 0 ? 0 : 1;
  best->p_P = Eigen::Vector3d(p.x(), p.y(), 0.0);
  best->normal_P = Eigen::Vector3d(0, 0, o.z() >= 0 ? 1.0 : -1.0);
  return true;
}

}  // namespace paintbrush::client::sim

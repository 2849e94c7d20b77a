// The cameras of coopreach/camera/ on the engine: the same formulas as pinhole.py and rig.py.
#include "camera.hpp"

#include <Eigen/LU>

#include <cmath>
#include <stdexcept>

namespace {

Eigen::Vector3d world(const Eigen::VectorXd& x) {
  if (x.size() == 2) return Eigen::Vector3d(x(0), x(1), 0.0);
  return x.head<3>();
}

Eigen::Vector3d camera_point(const PinholeCam& c, const Eigen::VectorXd& x) {
  return c.R.transpose() * (world(x) - c.t);
}

Eigen::Vector2d project(const PinholeCam& c, const Eigen::VectorXd& x) {
  const Eigen::Vector3d P = camera_point(c, x);
  return c.scale * Eigen::Vector2d(P(0) / P(2), P(1) / P(2)) + c.c;
}

// The (2, 3) interaction matrix at the measured pixel p and depth Z (rig.py _interaction).
Eigen::Matrix<double, 2, 3> interaction(const PinholeCam& c, const Eigen::Vector2d& p,
                                        double Z) {
  const Eigen::Vector2d n = (p - c.c) / c.scale;
  Eigen::Matrix<double, 2, 3> L;
  L << 1.0, 0.0, -n(0), 0.0, 1.0, -n(1);
  L *= c.scale / Z;
  return L * c.R.transpose();
}

Eigen::VectorXd rig_features(int kind, const std::vector<PinholeCam>& cams,
                             const Eigen::VectorXd& x) {
  if (kind == 1) {
    Eigen::VectorXd s(3);
    s.head<2>() = project(cams[0], x);
    s(2) = camera_point(cams[0], x)(2);
    return s;
  }
  Eigen::VectorXd s(2 * cams.size());
  for (size_t i = 0; i < cams.size(); ++i) s.segment<2>(2 * i) = project(cams[i], x);
  return s;
}

}  // namespace

Eigen::VectorXd ImageBlock::features(const Eigen::VectorXd& x) const {
  return rig_features(kind, cams, x);
}

Eigen::VectorXd ImageBlock::believed_features(const Eigen::VectorXd& x) const {
  Eigen::VectorXd s = rig_features(kind, believed, x);
  if (kind == 1) s(2) *= depth_scale;
  return s;
}

Eigen::MatrixXd ImageBlock::estimated_jacobian(const Eigen::VectorXd& s) const {
  if (kind == 0)
    return interaction(believed[0], s.head<2>(), height).leftCols(k);
  if (kind == 1) {
    Eigen::MatrixXd J(3, 3);
    J.topRows<2>() = interaction(believed[0], s.head<2>(), depth_scale * s(2));
    J.row(2) = believed[0].R.col(2).transpose();
    return J;
  }
  // stereo: depths by the believed cameras' triangulation (midpoint of the two rays)
  Eigen::Vector3d d[2];
  for (int i = 0; i < 2; ++i) {
    const PinholeCam& c = believed[i];
    const Eigen::Vector2d n = (s.segment<2>(2 * i) - c.c) / c.scale;
    d[i] = c.R * Eigen::Vector3d(n(0), n(1), 1.0);
  }
  const Eigen::Vector3d o = believed[1].t - believed[0].t;
  Eigen::Matrix2d A;
  A << d[0].dot(d[0]), -d[0].dot(d[1]), d[0].dot(d[1]), -d[1].dot(d[1]);
  const Eigen::Vector2d lam = A.partialPivLu().solve(Eigen::Vector2d(o.dot(d[0]), o.dot(d[1])));
  Eigen::MatrixXd J(4, 3);
  for (int i = 0; i < 2; ++i)
    J.middleRows<2>(2 * i) = interaction(believed[i], s.segment<2>(2 * i), lam(i));
  return J;
}

bool ImageBlock::visible(const Eigen::VectorXd& x) const {
  for (const auto& c : cams) {
    if (!(camera_point(c, x)(2) > 0)) return false;
    const Eigen::Vector2d p = project(c, x);
    if (!(p(0) >= 0 && p(0) < c.size(0) && p(1) >= 0 && p(1) < c.size(1))) return false;
  }
  return true;
}

Eigen::VectorXd ImageBlock::force(const Eigen::VectorXd& x) const {
  if (blind) return Eigen::VectorXd::Zero(k);
  const Eigen::VectorXd s = override_s ? *override_s : features(x);
  return estimated_jacobian(s).transpose() * (Ks * (s - s_d));
}

// Cameras on the engine: coopreach/camera/pinhole.py and rig.py, and the image-space spring
// of coopreach/terms/image_spring.py (ImageSpringBlock). Eigen only.
#pragma once

#include <Eigen/Core>

#include <vector>

// A pinhole camera: pixel p = scale (X/Z, Y/Z) + c, (X, Y, Z) = R^T (x - t).
struct PinholeCam {
  double scale = 1.0;            // f / rho [px]
  Eigen::Vector2d c;             // principal point [px]
  Eigen::Vector2d size;          // image width, height [px]
  Eigen::Matrix3d R;             // camera axes in the world (columns)
  Eigen::Vector3d t;             // optical centre, world [m]
};

// tau_side -= J_side^T Jhat(s)^T Ks (s - s_d), s the rig's features of the end point, or the
// frame a sampled controller holds (override), or nothing before the first frame (blind).
struct ImageBlock {
  int side = 0, kind = 0, k = 2, m = 2;  // kind 0: top, 1: fixed (RGB-D), 2: stereo
  std::vector<PinholeCam> cams, believed;
  double height = 1.0;                   // the top camera's depth [m]
  double depth_scale = 1.0;              // an RGB-D rig's believed depth / measured
  Eigen::MatrixXd Ks;
  Eigen::VectorXd s_d;
  const Eigen::VectorXd* override_s = nullptr;
  bool blind = false;

  Eigen::VectorXd features(const Eigen::VectorXd& x) const;           // true cameras
  Eigen::VectorXd believed_features(const Eigen::VectorXd& x) const;  // as calibrated
  Eigen::MatrixXd estimated_jacobian(const Eigen::VectorXd& s) const; // (m, k)
  bool visible(const Eigen::VectorXd& x) const;
  // the task force Jhat^T Ks (s - s_d) (k) at the end point x, honouring override / blind
  Eigen::VectorXd force(const Eigen::VectorXd& x) const;
  int pixel_count() const { return kind == 1 ? 2 : m; }
};

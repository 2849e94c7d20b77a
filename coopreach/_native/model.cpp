// The model builder: Pinocchio's model rebuilt from the Python-side pin.Model (joint types
// RX/RY/RZ, placements, inertias, armature, gravity, end-point frames). It runs once per
// loop, so setup.py builds it at -O1 (GLUE_OPT); the manifold step q (+) dq, which the
// integrators call at every stage, is in dynamics.cpp.
#include <stdexcept>

#include "pin_model.hpp"

FastLoop::FastLoop(const std::vector<JointSpec>& joints, const Eigen::Vector3d& gravity,
                   const VectorXd& armature, const std::vector<int>& ee_parents,
                   const std::vector<Eigen::Matrix4d>& ee_placements,
                   const std::vector<int>& v_starts, const std::vector<int>& v_sizes, int k,
                   const std::vector<int>& spring_arms, const std::vector<MatrixXd>& spring_Kp,
                   const std::vector<VectorXd>& spring_xd, const MatrixXd& A,
                   const MatrixXd& B, const VectorXd& c, const MatrixXd& D,
                   const std::vector<int>& gravity_arms)
    : pin_(new PinModel), k_(k), spring_arms_(spring_arms), spring_Kp_(spring_Kp),
      spring_xd_(spring_xd), gravity_arms_(gravity_arms), A_(A), B_(B), c_(c), D_(D) {
  if (spring_Kp_.size() != spring_arms_.size() || spring_xd_.size() != spring_arms_.size())
    throw std::invalid_argument("one Kp and one x_d per task spring");
  spring_r0_.assign(spring_arms_.size(), INFINITY);
  Model& model = pin_->model;
  for (const auto& j : joints) {
    pin::SE3 M(j.placement.topLeftCorner<3, 3>(), j.placement.topRightCorner<3, 1>());
    pin::JointIndex id;
    if (j.axis == 'x')
      id = model.addJoint(j.parent, pin::JointModelRX(), M, j.name);
    else if (j.axis == 'y')
      id = model.addJoint(j.parent, pin::JointModelRY(), M, j.name);
    else
      id = model.addJoint(j.parent, pin::JointModelRZ(), M, j.name);
    model.appendBodyToJoint(id, pin::Inertia(j.mass, j.lever, j.inertia), pin::SE3::Identity());
  }
  if (armature.size() != model.nv) throw std::invalid_argument("armature size");
  model.armature = armature;
  model.gravity.linear(gravity);
  for (size_t i = 0; i < ee_parents.size(); ++i) {
    pin::SE3 M(ee_placements[i].topLeftCorner<3, 3>(), ee_placements[i].topRightCorner<3, 1>());
    pin_->frames.push_back(model.addFrame(
        pin::Frame("ee" + std::to_string(i), ee_parents[i], M, pin::OP_FRAME)));
  }
  v_starts_ = v_starts;
  v_sizes_ = v_sizes;
  pin_->data = Data(model);
  pin_->J = Data::Matrix6x::Zero(6, model.nv);
  tau_ = VectorXd::Zero(model.nv);
  nv_ = model.nv;
  dx_ = VectorXd::Zero(k_);
  f_ = VectorXd::Zero(k_);
  Dv_ = VectorXd::Zero(model.nv);
}

FastLoop::~FastLoop() = default;

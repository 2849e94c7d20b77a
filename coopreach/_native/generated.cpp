// The engine's generated dynamics (generated.hpp): Pinocchio's data filled from the
// generated kinematics, so that the torque terms' updateFramePlacement and getFrameJacobian
// (dynamics.cpp) read the same placements and joint Jacobians as after
// computeJointJacobians; the generated gravity and ABA in place of Pinocchio's.
#include <stdexcept>

#include "pin_model.hpp"

void GeneratedFn::setup(std::uintptr_t address, const std::vector<long>& work) {
  if (address == 0 || work.size() != 4)
    throw std::invalid_argument("generated function: an address and its four work sizes");
  fn = reinterpret_cast<decltype(fn)>(address);
  arg.assign(std::max<long>(work[0], 3), nullptr);
  res.assign(std::max<long>(work[1], 2), nullptr);
  iw.assign(std::max<long>(work[2], 1), 0);
  w.assign(std::max<long>(work[3], 1), 0.0);
}

void FastLoop::set_generated(std::uintptr_t kinematics, const std::vector<long>& kin_work,
                             std::uintptr_t gravity, const std::vector<long>& grav_work,
                             std::uintptr_t aba, const std::vector<long>& aba_work,
                             std::uintptr_t energies, const std::vector<long>& energies_work,
                             const std::vector<int>& frame_joints) {
  const Model& model = pin_->model;
  if (frame_joints.size() != pin_->frames.size() || v_starts_.size() != 2)
    throw std::invalid_argument("generated dynamics: two arms, one parent joint per end frame");
  for (size_t i = 0; i < frame_joints.size(); ++i)
    if (frame_joints[i] != static_cast<int>(model.frames[pin_->frames[i]].parentJoint))
      throw std::invalid_argument("generated dynamics: the end frames' parent joints differ");
  GeneratedDynamics& gd = gen_;
  gd.kinematics.setup(kinematics, kin_work);
  gd.gravity.setup(gravity, grav_work);
  gd.aba.setup(aba, aba_work);
  gd.energies.setup(energies, energies_work);
  gd.frame_joints = frame_joints;
  gd.oMi = VectorXd::Zero(12 * static_cast<long>(frame_joints.size()));
  gd.J = MatrixXd::Zero(6, nv_);
  gd.g = VectorXd::Zero(nv_);
  gd.a = VectorXd::Zero(nv_);
  gd.on = true;
}

void FastLoop::clear_generated() { gen_.on = false; }

// data.oMi of the end frames' parents and data.J at q (as computeJointJacobians)
void FastLoop::gen_kinematics(const VectorXd& q) {
  GeneratedDynamics& gd = gen_;
  gd.kinematics.arg[0] = q.data();
  gd.kinematics.res[0] = gd.oMi.data();
  gd.kinematics.res[1] = gd.J.data();
  Data& data = pin_->data;
  if (!gd.kinematics.call()) {
    gd.oMi.setConstant(NAN);
    gd.J.setConstant(NAN);
  }
  for (size_t i = 0; i < gd.frame_joints.size(); ++i) {
    pin::SE3& M = data.oMi[gd.frame_joints[i]];
    M.rotation() = Eigen::Map<const Eigen::Matrix3d>(gd.oMi.data() + 12 * i);
    M.translation() = Eigen::Map<const Eigen::Vector3d>(gd.oMi.data() + 12 * i + 9);
  }
  data.J = gd.J;
}

const VectorXd& FastLoop::gen_gravity(const VectorXd& q) {
  GeneratedDynamics& gd = gen_;
  gd.gravity.arg[0] = q.data();
  gd.gravity.res[0] = gd.g.data();
  if (!gd.gravity.call()) gd.g.setConstant(NAN);
  return gd.g;
}

const VectorXd& FastLoop::gen_aba(const VectorXd& q, const VectorXd& v, const VectorXd& tau) {
  GeneratedDynamics& gd = gen_;
  gd.aba.arg[0] = q.data();
  gd.aba.arg[1] = v.data();
  gd.aba.arg[2] = tau.data();
  gd.aba.res[0] = gd.a.data();
  if (!gd.aba.call()) gd.a.setConstant(NAN);
  return gd.a;
}

// each arm's kinetic energy K[i] and gravity potential P[i] at (q, v)
void FastLoop::gen_energies(const VectorXd& q, const VectorXd& v, double* K, double* P) {
  GeneratedDynamics& gd = gen_;
  gd.energies.arg[0] = q.data();
  gd.energies.arg[1] = v.data();
  gd.energies.res[0] = K;
  gd.energies.res[1] = P;
  if (!gd.energies.call()) K[0] = K[1] = P[0] = P[1] = NAN;
}

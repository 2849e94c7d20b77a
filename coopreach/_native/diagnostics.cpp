// Per sample, for n arms (2 for a pair): end points (N, n k), torques (N, nv), each arm's
// kinetic energy (N, n) (its block of M, not M itself), gravity potential (N, n) and
// end-point velocity J(q) v (N, n k:
// the translational rows of the frame Jacobian, LOCAL_WORLD_ALIGNED, as DualArm.jacobians
// and coopreach.natural_motion.end_point_velocities take them). The joint Jacobians are
// computed once per sample, for the torque and the end frames.
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include "pin_model.hpp"

Diagnostics FastLoop::diagnostics(const RowMatrixXd& Q, const RowMatrixXd& V) {
  const Model& model = pin_->model;
  Data& data = pin_->data;
  const int N = static_cast<int>(Q.rows());
  Diagnostics out;
  const int n_arms = static_cast<int>(pin_->frames.size());  // 2 for a pair, N for a team
  out.X.resize(N, n_arms * k_);
  out.T.resize(N, nv_);
  out.K = RowMatrixXd::Zero(N, n_arms);
  out.P = RowMatrixXd::Zero(N, n_arms);
  out.Xdot.resize(N, n_arms * k_);
  // the arm (0 left, 1 right) that moves each joint's body, by its velocity index
  std::vector<int> arm_of(model.njoints, -1);
  for (int jj = 1; jj < model.njoints; ++jj) {
    const int idx = model.joints[jj].idx_v();
    for (size_t i = 0; i < v_starts_.size(); ++i)
      if (idx >= v_starts_[i] && idx < v_starts_[i] + v_sizes_[i]) arm_of[jj] = static_cast<int>(i);
  }
  VectorXd q(nv_), v(nv_);
  for (int j = 0; j < N; ++j) {
    q = Q.row(j).transpose();
    v = V.row(j).transpose();
    // the kinematics (data.oMi and the joint Jacobians), once for the torque and the frames
    // (generated: torques_from_kinematics computes the end frames, generated.cpp)
    if (!gen_.on) pin::computeJointJacobians(model, data, q);
    out.T.row(j) = torques_from_kinematics(q, v).transpose();
    for (size_t i = 0; i < pin_->frames.size(); ++i) {
      const FrameView fr = end_frame(static_cast<int>(i));
      out.X.row(j).segment(i * k_, k_) = fr.x.head(k_).transpose();
      // J_i v_i row by row, summed over the columns in order from 0: the sums of Eigen's
      // gemv kernel (no FMA in this build) without its dispatch for a 2x2 block (~0.1 ms of
      // a 6001-sample run)
      const int c0 = v_starts_[i], nc = v_sizes_[i];
      for (int r = 0; r < k_; ++r) {
        double acc = 0.0;
        for (int c = 0; c < nc; ++c) acc += fr.J(r, c0 + c) * v(c0 + c);
        out.Xdot(j, i * k_ + r) = acc;
      }
    }
    if (gen_.on) {  // generated.cpp: K and P of both arms
      gen_energies(q, v, out.K.row(j).data(), out.P.row(j).data());
      continue;
    }
    // gravity potential of each arm's bodies: P_i = -sum m g . c (DualArm.gravity_potentials)
    for (int jj = 1; jj < model.njoints; ++jj) {
      const int i = arm_of[jj];
      if (i < 0) continue;
      const pin::Inertia& I = model.inertias[jj];
      out.P(j, i) -= I.mass() * model.gravity.linear().dot(data.oMi[jj].act(I.lever()));
    }
    // each arm's kinetic energy 1/2 v_i^T M_ii v_i (crba's upper triangle, armature included)
    pin::crba(model, data, q);
    data.M.triangularView<Eigen::StrictlyLower>() =
        data.M.transpose().triangularView<Eigen::StrictlyLower>();
    for (size_t i = 0; i < pin_->frames.size(); ++i) {
      const auto vi = v.segment(v_starts_[i], v_sizes_[i]);
      out.K(j, i) = 0.5 * vi.dot(data.M.block(v_starts_[i], v_starts_[i], v_sizes_[i],
                                              v_sizes_[i]) * vi);
    }
  }
  return out;
}

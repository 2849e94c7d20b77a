// The torque and acceleration of the loop: the primitives of coopreach.terms
//     tau = c - A q - B v                 linear joint block (every linear term, summed)
//         - sum_s J_{i(s)}^T Kp_s (x_{i(s)} - x_d,s)   task springs on end frames
//         + g_i(q) for the arms flagged     gravity compensation
//         + sum_b G_b zhat_b               delayed blocks (the past from the history)
//     a   = ABA(q, v, tau)
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include "pin_model.hpp"

const VectorXd& FastLoop::acceleration(const VectorXd& q, const VectorXd& v) {
  torques(q, v);
  return pin::aba(pin_->model, pin_->data, q, v, tau_);
}

const VectorXd& FastLoop::acceleration_with(double t, const VectorXd& q, const VectorXd& v,
                                            const VectorXd& extra) {
  torques_at(t, q, v);
  tau_ += extra;
  return pin::aba(pin_->model, pin_->data, q, v, tau_);
}

const VectorXd& FastLoop::torques(const VectorXd& q, const VectorXd& v) {
  const Model& model = pin_->model;
  Data& data = pin_->data;
  tau_.noalias() = c_;
  tau_.noalias() -= A_ * q;
  tau_.noalias() -= B_ * v;
  if (!spring_arms_.empty()) {
    pin::computeJointJacobians(model, data, q);
    for (size_t s = 0; s < spring_arms_.size(); ++s) {
      const int i = spring_arms_[s];
      const pin::SE3& oMf = pin::updateFramePlacement(model, data, pin_->frames[i]);
      pin_->J.setZero();
      pin::getFrameJacobian(model, data, pin_->frames[i], pin::LOCAL_WORLD_ALIGNED, pin_->J);
      dx_ = oMf.translation().head(k_) - spring_xd_[s];
      f_.noalias() = spring_Kp_[s] * dx_;
      tau_.segment(v_starts_[i], v_sizes_[i]).noalias() -=
          pin_->J.topRows(k_).middleCols(v_starts_[i], v_sizes_[i]).transpose() * f_;
    }
  }
  if (gravity_arms_[0] || gravity_arms_[1]) {
    const VectorXd& g = pin::computeGeneralizedGravity(model, data, q);
    for (size_t i = 0; i < v_starts_.size(); ++i)
      if (gravity_arms_[i]) tau_.segment(v_starts_[i], v_sizes_[i]) += g.segment(v_starts_[i], v_sizes_[i]);
  }
  for (auto& b : blocks_) {
    const int src = b.source, n = v_sizes_[src];
    const double T = b.profile.T(t_);
    if (T == 0.0 && b.profile.a.size() == 0) {
      b.zhat = (b.signal == 0 ? q : v).segment(v_starts_[src], n);
    } else {
      history_.at(t_ - T, past_);
      b.zhat = past_.segment(b.signal * nv_ + v_starts_[src], n);
    }
    if (b.modulate) b.zhat *= std::sqrt(1.0 - b.profile.Tdot(t_));
    tau_.segment(v_starts_[b.receiver], v_sizes_[b.receiver]).noalias() += b.G * b.zhat;
  }
  return tau_;
}

// The sampled-data run on the engine: coopreach/sampled/driver.py's simulate_sampled with
// the controller of coopreach/sampled/controller.py, the same arithmetic in the same order
// (encoders, velocity estimate, clip, computation delay, hold; RK4 with the audit).
// Eigen only: the two FastLoops (controller terms, plant terms) do the Pinocchio work.
#include <chrono>
#include <stdexcept>

#include "loop.hpp"

SampledRun::SampledRun(FastLoop* ctrl, FastLoop* plant, const SampledSettings& s,
                       const VectorXd& q0, const VectorXd& v0)
    : ctrl_(ctrl), plant_(plant), s_(s) {
  const int nv = ctrl->nv();
  if (plant->nv() != nv || q0.size() != nv || v0.size() != nv)
    throw std::invalid_argument("sampled run: controller, plant and state sizes differ");
  if (s.effort.size() && s.effort.size() != nv)
    throw std::invalid_argument("sampled run: effort limits need one entry per joint");
  if (s.inner < 1 || s.per_out < 1 || !(s.period > 0))
    throw std::invalid_argument("sampled run: period, inner steps and output ratio");
  st_.q = q0; st_.v = v0;
  st_.held = VectorXd::Zero(nv); st_.pending = VectorXd::Zero(nv);
  st_.q_prev = VectorXd::Zero(nv); st_.v_est = VectorXd::Zero(nv);
  st_.clipped = Eigen::VectorXi::Zero(nv);
}

// SampledController.step(t, *Encoders.read(q, v)).
void SampledRun::step(double t, const VectorXd* noise) {
  qm_ = st_.q;
  if (noise) qm_ += *noise;
  if (s_.resolution > 0)  // numpy.round: half to even, as nearbyint in the default mode
    for (int j = 0; j < qm_.size(); ++j)
      qm_(j) = s_.resolution * std::nearbyint(qm_(j) / s_.resolution);
  if (s_.filter) {
    const VectorXd& prev = st_.has_prev ? st_.q_prev : qm_;
    const VectorXd d = (qm_ - prev) / s_.period;
    st_.v_est = s_.alpha * st_.v_est + (1.0 - s_.alpha) * d;
    vm_ = st_.v_est;
  } else {
    vm_ = st_.v;
  }
  st_.q_prev = qm_;
  st_.has_prev = true;
  if (s_.frames_every > 0 && !ctrl_->images().empty()) {
    if (!st_.frames.empty() && st_.frames.back().t == t) st_.frames.back().qm = qm_;
    set_image(t);
  }
  tau_ = ctrl_->torques_at(t, qm_, vm_);
  clear_image();
  if (s_.effort.size()) {
    bool any = false;
    for (int j = 0; j < tau_.size(); ++j) {
      const double lim = s_.effort(j);
      if (tau_(j) > lim || tau_(j) < -lim) {
        st_.clipped(j) += 1;
        any = true;
        tau_(j) = std::min(std::max(tau_(j), -lim), lim);
      }
    }
    st_.clipped_samples += any;
  }
  st_.steps += 1;
  if (s_.computation_delay) {
    st_.held.swap(st_.pending);
    st_.pending = tau_;
  } else {
    st_.held = tau_;
  }
}

// VisualFeedback.frame: the features of the true end points, with pixel noise; false when a
// point is not seen (the Python side raises the CameraError with its message).
bool SampledRun::expose(double t, const VectorXd& q, const VectorXd* pixel_noise) {
  const ImageBlock& rig = ctrl_->images().front();  // the scenario's one rig
  const std::vector<VectorXd> x = ctrl_->end_points(q);
  Frame f;
  f.t = t;
  f.arrival = t + s_.latency;
  const int np = rig.pixel_count();
  for (int i = 0; i < 2; ++i) {
    if (!rig.visible(x[i])) return false;
    f.s[i] = rig.features(x[i]);
    if (pixel_noise) f.s[i].head(np) += pixel_noise->segment(i * np, np);
  }
  st_.frames.push_back(f);
  st_.n_frames += 1;
  return true;
}

// VisualFeedback.features: the newest arrived frame, held or predicted, for every image
// spring; blind before the first frame arrives.
void SampledRun::set_image(double t) {
  while (!st_.frames.empty() && st_.frames.front().arrival <= t + 1e-12) {
    st_.latest = st_.frames.front();
    st_.frames.pop_front();
    st_.has_frame = true;
  }
  std::vector<ImageBlock>& blocks = ctrl_->images();
  if (!st_.has_frame) {
    for (auto& b : blocks) b.blind = true;
    return;
  }
  if (s_.predict) {
    const std::vector<VectorXd> now = ctrl_->end_points(qm_), then = ctrl_->end_points(st_.latest.qm);
    const ImageBlock& rig = blocks.front();
    for (int i = 0; i < 2; ++i)
      predicted_[i] = st_.latest.s[i] + rig.believed_features(now[i]) -
                      rig.believed_features(then[i]);
    for (auto& b : blocks) b.override_s = &predicted_[b.side];
  } else {
    for (auto& b : blocks) b.override_s = &st_.latest.s[b.side];
  }
}

void SampledRun::clear_image() {
  for (auto& b : ctrl_->images()) {
    b.override_s = nullptr;
    b.blind = false;
  }
}

// One RK4 stage: the plant's acceleration under the held torque, the dissipation rate and
// the injected power w^T (tau_h - tau_c(t, q, v)) (w = v: a compiled loop has no reference
// velocity).
void SampledRun::stage(double t, const VectorXd& q, const VectorXd& v, VectorXd& a,
                       double& rd, double& re) {
  a = plant_->acceleration_with(t, q, v, st_.held);
  rd = plant_->rate(v);
  tc_ = ctrl_->torques_at(t, q, v);
  rd = ctrl_->rate(v) + rd;
  re = v.dot(st_.held - tc_);
}

SampledAdvance SampledRun::advance(long k0, long k1, long n_samples, const RowMatrixXd& noise,
                         Eigen::Ref<RowMatrixXd> Q, Eigen::Ref<RowMatrixXd> V,
                         Eigen::Ref<RowMatrixXd> DE, Eigen::Ref<RowMatrixXd> Tau,
                         const RowMatrixXd& frame_noise,
                         const std::function<bool()>& interrupted) {
  // signals are polled every POLL_S of wall time (coopreach/budget.py), the clock read every
  // POLL_EVERY inner steps (a step is 4 right-hand sides, microseconds)
  constexpr double POLL_S = 0.05;
  constexpr long POLL_EVERY = 16;
  auto last_poll = std::chrono::steady_clock::now();
  long since_poll = 0;
  const int nv = ctrl_->nv();
  const bool camera = s_.frames_every > 0 && !ctrl_->images().empty();
  long frame_row = 0;
  VectorXd pn;
  const bool noisy = noise.size() > 0;
  if (noisy && (noise.rows() < k1 - k0 || noise.cols() != nv))
    throw std::invalid_argument("sampled run: noise rows");
  VectorXd q = st_.q, v = st_.v, q2(nv), q3(nv), q4(nv), v2(nv), v3(nv), v4(nv), a1(nv),
      a2(nv), a3(nv), a4(nv), dq(nv), tmp(nv), nk(nv);
  const double T = s_.period, h = T / s_.inner, h2 = 0.5 * h, w6 = h / 6.0;
  double r1, r2, r3, r4, e1, e2, e3, e4;
  for (long k = k0; k < k1; ++k) {
    const double t = static_cast<double>(k) * T;
    st_.q = q; st_.v = v;
    if (camera && k % s_.frames_every == 0) {
      const bool with_noise = frame_noise.size() > 0;
      if (with_noise) pn = frame_noise.row(frame_row).transpose();
      frame_row += 1;
      if (!expose(t, q, with_noise ? &pn : nullptr)) {
        st_.invisible_at = k;
        return {Status::invisible, k};
      }
    }
    if (noisy) nk = noise.row(k - k0).transpose();
    step(t, noisy ? &nk : nullptr);
    if (k % s_.per_out == 0) {
      const long i = k / s_.per_out;
      Q.row(i) = q.transpose();
      V.row(i) = v.transpose();
      DE(i, 0) = st_.dissipated;
      DE(i, 1) = st_.injected;
      Tau.row(i) = (st_.held + plant_->torques_at(t, q, v)).transpose();
    }
    if (k == n_samples) break;
    for (int j = 0; j < s_.inner; ++j) {
      const double ts = t + j * h;
      stage(ts, q, v, a1, r1, e1);
      dq = h2 * v;
      ctrl_->integrate(q, dq, q2);
      v2 = v + h2 * a1;
      stage(ts + h2, q2, v2, a2, r2, e2);
      dq = h2 * v2;
      ctrl_->integrate(q, dq, q3);
      v3 = v + h2 * a2;
      stage(ts + h2, q3, v3, a3, r3, e3);
      dq = h * v3;
      ctrl_->integrate(q, dq, q4);
      v4 = v + h * a3;
      stage(ts + h, q4, v4, a4, r4, e4);
      dq = w6 * (v + 2.0 * v2 + 2.0 * v3 + v4);
      ctrl_->integrate(q, dq, tmp);
      v = v + w6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
      q = tmp;
      st_.dissipated = st_.dissipated + w6 * (r1 + 2.0 * r2 + 2.0 * r3 + r4);
      st_.injected = st_.injected + w6 * (e1 + 2.0 * e2 + 2.0 * e3 + e4);
      if (interrupted && ++since_poll >= POLL_EVERY) {
        since_poll = 0;
        const auto now = std::chrono::steady_clock::now();
        if (std::chrono::duration<double>(now - last_poll).count() >= POLL_S) {
          last_poll = now;
          if (interrupted()) {  // the period is left unfinished: the run ends here
            st_.q = q; st_.v = v;
            return {Status::interrupted, -1};
          }
        }
      }
    }
    st_.q = q; st_.v = v;
    if (!q.allFinite() || !v.allFinite() || q.cwiseAbs().maxCoeff() >= s_.blowup ||
        v.cwiseAbs().maxCoeff() >= s_.blowup)
      return {Status::diverged, k};
  }
  return {Status::ok, -1};
}

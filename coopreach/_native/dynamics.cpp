// The torque and acceleration of the loop: the primitives of coopreach.terms
//     tau = c - A q - B v                 linear joint block (every linear term, summed)
//         - sum_s J_{i(s)}^T Kp_s (x_{i(s)} - x_d,s)   task springs on end frames
//         + g_i(q) for the arms flagged     gravity compensation
//         + sum_b G_b zhat_b               delayed blocks (the past from the history)
//         - b v_i + sqrt(2b) S_i r_i        wave channels (wave.cpp)
//         - f tanh(v / eps)                 smoothed Coulomb friction (plant)
//         - dP/dq                           joint-limit barrier
//         + tau_e(q, v, x, J)               energy terms' generated C (EnergyBlock)
//     (a task spring may be saturated: f = Kp dx min(1, r0 / r), r = |dx|_Kp)
//     a   = ABA(q, v, tau)
//
// The acceleration runs ABA (world convention) pass by pass (aba_world.hpp: Pinocchio's own
// passes, vendored): its first forward pass, which reads q and v but not tau, leaves the
// joint placements data.oMi and the joint Jacobian data.J exactly as computeJointJacobians
// leaves them; the torque is assembled from them (the end frames' placements and
// Jacobians), then ABA's backward and second forward passes run on it. The kinematics are
// computed once per evaluation instead of twice; the arithmetic of each quantity is
// Pinocchio's own, in the order pinocchio::aba(..., Convention::WORLD) runs it.
//
// Every acceleration the engine computes goes through FastLoop::evaluate (the integrators,
// the sampled run's plant, the bindings): the one place where the rigid-body dynamics meet
// the controller's torque.
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <chrono>

#include "aba_world.hpp"
#include "pin_model.hpp"

// ABA's first forward pass (aba_world::kinematics): placements, Jacobian columns, spatial
// velocities, bias accelerations and articulated inertias at (q, v).
void FastLoop::aba_forward_kinematics(const VectorXd& q, const VectorXd& v) {
  coopreach::aba_world::kinematics(pin_->model, pin_->data, q, v);
}

// The dynamics evaluation: a = ABA(q, v, tau(t_, q, v) + extra), extra (nv) or none. The
// rigid-body kinematics of ABA's first pass serve the torque, then ABA finishes under it.
const VectorXd& FastLoop::evaluate(const VectorXd& q, const VectorXd& v,
                                   const VectorXd* extra) {
  if (gen_.on) {  // the generated dynamics (generated.cpp): their own kinematics and ABA
    torques_from_kinematics(q, v);
    if (extra) tau_ += *extra;
    return gen_aba(q, v, tau_);
  }
  aba_forward_kinematics(q, v);
  torques_from_kinematics(q, v);
  if (extra) tau_ += *extra;
  return coopreach::aba_world::finish(pin_->model, pin_->data, tau_);
}

VectorXd FastLoop::aba(const VectorXd& q, const VectorXd& v, const VectorXd& tau) {
  if (q.size() != pin_->model.nq || v.size() != nv_ || tau.size() != nv_)
    throw std::invalid_argument("aba: q (nq), v (nv) and tau (nv)");
  aba_forward_kinematics(q, v);
  return coopreach::aba_world::finish(pin_->model, pin_->data, tau);
}

MatrixXd FastLoop::end_jacobian(int i, const VectorXd& q, const VectorXd& v) {
  if (i < 0 || i >= static_cast<int>(pin_->frames.size()))
    throw std::invalid_argument("end_jacobian: an end frame index");
  if (q.size() != pin_->model.nq || v.size() != nv_)
    throw std::invalid_argument("end_jacobian: q (nq) and v (nv)");
  aba_forward_kinematics(q, v);
  pin::updateFramePlacement(pin_->model, pin_->data, pin_->frames[i]);
  pin_->J.setZero();
  pin::getFrameJacobian(pin_->model, pin_->data, pin_->frames[i], pin::LOCAL_WORLD_ALIGNED,
                        pin_->J);
  return pin_->J;
}

// q_out = q (+) dq on the configuration manifold (pinocchio::integrate)
void FastLoop::integrate(const VectorXd& q, const VectorXd& dq, VectorXd& q_out) const {
  pin::integrate(pin_->model, q, dq, q_out);
}

// End frame i at the last kinematics: the generated outputs (generated.cpp) or Pinocchio's
// data (after computeJointJacobians or ABA's first pass at the same q).
FrameView FastLoop::end_frame(int i) {
  if (gen_.on)
    return FrameView{Eigen::Map<const Eigen::Vector3d>(gen_.x.data() + 3 * i),
                     {gen_.J.data() + 3 * static_cast<long>(nv_) * i, 3, nv_,
                      Eigen::OuterStride<>(3)}};
  const pin::SE3& oMf = pin::updateFramePlacement(pin_->model, pin_->data, pin_->frames[i]);
  pin_->J.setZero();
  pin::getFrameJacobian(pin_->model, pin_->data, pin_->frames[i], pin::LOCAL_WORLD_ALIGNED,
                        pin_->J);
  return FrameView{Eigen::Map<const Eigen::Vector3d>(oMf.translation().data()),
                   {pin_->J.data(), 6, nv_, Eigen::OuterStride<>(6)}};
}

bool FastLoop::needs_kinematics() const {
  if (!spring_arms_.empty() || !images_.empty()) return true;
  for (const auto& e : energies_)
    if (e.uses_x) return true;
  return false;
}

const VectorXd& FastLoop::acceleration(const VectorXd& q, const VectorXd& v) {
  return evaluate(q, v, nullptr);
}

const VectorXd& FastLoop::acceleration_with(double t, const VectorXd& q, const VectorXd& v,
                                            const VectorXd& extra) {
  t_ = t;
  return evaluate(q, v, &extra);
}

const VectorXd& FastLoop::torques(const VectorXd& q, const VectorXd& v) {
  if (needs_kinematics() && !gen_.on) pin::computeJointJacobians(pin_->model, pin_->data, q);
  return torques_from_kinematics(q, v);
}

namespace {

// tau_i -= sum_p val x over row i's entries, for every row: the sum Eigen's dense gemv kernel
// forms for row i (in column order from 0.0; no FMA in this build; fewer than 128 columns, one
// column block), less the terms of its structural zeros, which add exact zeros to it (for a
// finite x). W entries a row (padded, SparseRows), unrolled.
// Sub: tau_i -= the row's sum; else out_i = the sum (an assignment's 0 + sum, which is the
// sum: it starts from +0.0, so it is never -0.0)
template <int W, bool Sub>
inline void rows_product(const SparseRows& M, const double* x, int n, double* tau) {
  const int* col = M.col.data();
  const double* val = M.val.data();
  for (int i = 0; i < n; ++i, col += W, val += W) {
    double acc = 0.0;
    for (int p = 0; p < W; ++p) acc += val[p] * x[col[p]];
    if (Sub)
      tau[i] -= acc;
    else
      tau[i] = acc;
  }
}

// tau -= M x (Sub) or tau = M x over M's nonzeros (find_nonzeros), each row's sum in column
// order from 0.0
template <bool Sub>
void product(const SparseRows& M, const double* x, int n, double* tau) {
  switch (M.width) {
    case 0:  // M = 0: tau - 0 is tau
      if (!Sub) std::fill(tau, tau + n, 0.0);
      return;
    case 1: rows_product<1, Sub>(M, x, n, tau); return;
    case 2: rows_product<2, Sub>(M, x, n, tau); return;
    case 3: rows_product<3, Sub>(M, x, n, tau); return;
    case 4: rows_product<4, Sub>(M, x, n, tau); return;
    default:
      for (int i = 0; i < n; ++i) {
        double acc = 0.0;
        for (int p = M.start[i]; p < M.start[i + 1]; ++p) acc += M.val[p] * x[M.col[p]];
        if (Sub)
          tau[i] -= acc;
        else
          tau[i] = acc;
      }
  }
}

void subtract_product(const SparseRows& M, const double* x, int n, double* tau) {
  product<true>(M, x, n, tau);
}

// tau[c] -= sum_{r < K} J(r, c) f[r] for the n columns c0.. of J (column-major, its columns
// `stride` apart): J^T f column by column, each summed over r in order from 0.0, as Eigen's
// row-major gemv kernel sums a row of J^T (a packet of two, then the remainder). K is fixed
// (2 or 3) so that f stays in registers: a loop over a runtime k stored f to the stack and
// read it back as one packet, a store-forwarding stall of ~a fifth of the torque's time.
template <int K>
inline void subtract_jt_f(const double* J, long stride, int c0, int n, const double* f,
                          double* tau) {
  double fr[K];
  for (int r = 0; r < K; ++r) fr[r] = f[r];
  for (int c = c0; c < c0 + n; ++c) {
    const double* col = J + c * stride;
    double acc = 0.0;
    for (int r = 0; r < K; ++r) acc += col[r] * fr[r];
    tau[c] -= acc;
  }
}

// A task spring's torque on its arm: tau -= J^T f, f = Kp (x - x_d) (each row summed from
// column 0, as Eigen's gemv), scaled by r0 / r when r = sqrt(dx^T f) > r0 (dx^T f summed from
// 0: Eigen's dot of K <= 3 terms).
template <int K>
inline void spring_torque(const FrameView& fr, const double* xd, const double* Kp, double r0,
                          int c0, int n, double* tau) {
  const double* x = fr.x.data();
  double dx[K], f[K];
  for (int r = 0; r < K; ++r) dx[r] = x[r] - xd[r];
  for (int r = 0; r < K; ++r) {
    double acc = 0.0;
    for (int c = 0; c < K; ++c) acc += Kp[r + c * K] * dx[c];  // Kp (K, K) column-major
    f[r] = acc;
  }
  if (std::isfinite(r0)) {
    double e = 0.0;
    for (int r = 0; r < K; ++r) e += dx[r] * f[r];
    const double rad = std::sqrt(std::max(e, 0.0));
    if (rad > r0) {
      const double scale = r0 / rad;
      for (int r = 0; r < K; ++r) f[r] *= scale;
    }
  }
  subtract_jt_f<K>(fr.J.data(), fr.J.outerStride(), c0, n, f, tau);
}

// M's nonzeros row by row in column order (SparseRows): padded to `width` entries a row when
// no row has more than 4, compressed rows otherwise
void find_nonzeros(const MatrixXd& M, SparseRows& out) {
  std::vector<std::vector<Eigen::Index>> rows(M.rows());
  int width = 0;
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    for (Eigen::Index j = 0; j < M.cols(); ++j)
      if (M(i, j) != 0.0) rows[i].push_back(j);  // NaN and infinite gains stay (non-finite tau)
    width = std::max(width, static_cast<int>(rows[i].size()));
  }
  out = SparseRows();
  out.width = width;
  out.start.push_back(0);
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    for (const Eigen::Index j : rows[i]) {
      out.col.push_back(static_cast<int>(j));
      out.val.push_back(M(i, j));
    }
    // padding: a zero gain times x_0, an exact zero added last (after the row's own terms)
    for (size_t p = rows[i].size(); width <= 4 && p < static_cast<size_t>(width); ++p) {
      out.col.push_back(0);
      out.val.push_back(0.0);
    }
    out.start.push_back(static_cast<int>(out.col.size()));
  }
}

}  // namespace

// Once, at construction (model.cpp): the structural zeros of A and B, and whether any arm's
// gravity is compensated.
void FastLoop::prepare_torques() {
  find_nonzeros(A_, A_nz_);
  find_nonzeros(B_, B_nz_);
  find_nonzeros(D_, D_nz_);
  gravity_any_ = std::any_of(gravity_arms_.begin(), gravity_arms_.end(),
                             [](int g) { return g != 0; });
  image_x_ = VectorXd::Zero(k_);
}

// Dv_ = D v over D's nonzeros, each row summed as Eigen's gemv sums it (rate, integrators.cpp)
void FastLoop::damping_product(const VectorXd& v) {
  product<false>(D_nz_, v.data(), nv_, Dv_.data());
}

// The torque's sums are Eigen's own, term by term (subtract_product, spring_torque): these
// loops replace its dynamic-size gemv calls, whose dispatch cost more than the arithmetic of
// these 2x2 to 14x14 products, without changing a bit of the result (for finite q and v).
const VectorXd& FastLoop::torques_from_kinematics(const VectorXd& q, const VectorXd& v) {
  const Model& model = pin_->model;
  Data& data = pin_->data;
  // the end frames, cos q and sin q (generated.cpp), unless the lanes computed them
  if (gen_.on && !lane_fed_) gen_kinematics(q);
  double* tau = tau_.data();
  // tau = c, tau -= A q, tau -= B v: Eigen's three passes, over A's and B's nonzeros
  std::copy(c_.data(), c_.data() + nv_, tau);
  subtract_product(A_nz_, q.data(), nv_, tau);
  subtract_product(B_nz_, v.data(), nv_, tau);
  for (size_t s = 0; s < spring_arms_.size(); ++s) {  // k_ = 2 or 3 (check_spec)
    const int i = spring_arms_[s];
    const FrameView fr = end_frame(i);
    const double* xd = spring_xd_[s].data();
    const double* Kp = spring_Kp_[s].data();
    if (k_ == 2)
      spring_torque<2>(fr, xd, Kp, spring_r0_[s], v_starts_[i], v_sizes_[i], tau);
    else
      spring_torque<3>(fr, xd, Kp, spring_r0_[s], v_starts_[i], v_sizes_[i], tau);
  }
  for (const auto& b : images_) {
    const int i = b.side;
    const FrameView fr = end_frame(i);
    image_x_ = fr.x.head(k_);  // no allocation: image_x_ has k entries (prepare_torques)
    const VectorXd f = b.force(image_x_);
    if (k_ == 2)
      subtract_jt_f<2>(fr.J.data(), fr.J.outerStride(), v_starts_[i], v_sizes_[i], f.data(), tau);
    else
      subtract_jt_f<3>(fr.J.data(), fr.J.outerStride(), v_starts_[i], v_sizes_[i], f.data(), tau);
  }
  if (gravity_any_) {
    const VectorXd& g =
        gen_.on ? gen_gravity(q) : pin::computeGeneralizedGravity(model, data, q);
    const double* gd = g.data();
    for (size_t i = 0; i < v_starts_.size(); ++i)
      if (gravity_arms_[i])
        for (int j = v_starts_[i]; j < v_starts_[i] + v_sizes_[i]; ++j) tau[j] += gd[j];
  }
  if (coulomb_f_.size())
    for (int j = 0; j < nv_; ++j)
      if (coulomb_f_(j) != 0.0) tau_(j) -= coulomb_f_(j) * std::tanh(v(j) / coulomb_eps_(j));
  if (bar_k_.size())
    for (int j = 0; j < nv_; ++j) {
      if (bar_k_(j) == 0.0) continue;
      const double dl = bar_margin_(j);
      // P(d) = k d^2 delta / (2 gap), d = delta - gap; tau = -P'(d) upper, +P'(d) lower
      for (int side = 0; side < 2; ++side) {
        const double gap = side == 0 ? bar_hi_(j) - q(j) : q(j) - bar_lo_(j);
        if (!(gap < dl)) continue;
        double dP = NAN;
        if (gap > 0) {
          const double d = dl - gap;
          dP = bar_k_(j) * dl * d * (2 * dl - d) / (2 * gap * gap);
        }
        tau_(j) += side == 0 ? -dP : dP;
      }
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
  if (!waves_.empty()) wave_torques(v);  // wave.cpp
  if (!energies_.empty()) energy_torques(q, v);
  return tau_;
}

// tau += each energy block's generated torque at (q, v) and, when it reads them, the end
// points and Jacobians from the kinematics in the data; its rate is kept for rate(v). A
// function that reports an error leaves a NaN torque: the run stops there as diverged.
void FastLoop::energy_torques(const VectorXd& q, const VectorXd& v) {
  for (auto& e : energies_) {
    if (e.uses_x)
      for (int i = 0; i < 2; ++i) {
        const FrameView fr = end_frame(i);
        e.x.segment(i * k_, k_) = fr.x.head(k_);
        e.J[i] = fr.J.topRows(k_).middleCols(v_starts_[i], v_sizes_[i]);
      }
    e.arg[0] = q.data();
    e.arg[1] = v.data();
    e.arg[2] = e.x.data();
    e.arg[3] = e.J[0].data();
    e.arg[4] = e.J[1].data();
    e.res[0] = e.out.data();
    e.res[1] = &e.rate;
    if (e.fn(e.arg.data(), e.res.data(), e.iw.data(), e.w.data(), 0) != 0) {
      e.out.setConstant(NAN);
      e.rate = NAN;
    }
    tau_ += e.out;
  }
}

void FastLoop::add_energy(std::uintptr_t fn, long sz_arg, long sz_res, long sz_iw, long sz_w,
                          bool uses_x) {
  if (fn == 0 || v_sizes_.size() != 2)
    throw std::invalid_argument("energy block: a function address and two arms");
  EnergyBlock e;
  e.fn = reinterpret_cast<CasadiFn>(fn);
  e.uses_x = uses_x;
  e.arg.assign(std::max<long>(sz_arg, 5), nullptr);
  e.res.assign(std::max<long>(sz_res, 2), nullptr);
  e.iw.assign(std::max<long>(sz_iw, 1), 0);
  e.w.assign(std::max<long>(sz_w, 1), 0.0);
  e.x = VectorXd::Zero(2 * k_);
  e.out = VectorXd::Zero(nv_);
  for (int i = 0; i < 2; ++i) e.J[i] = MatrixXd::Zero(k_, v_sizes_[i]);
  energies_.push_back(std::move(e));
}

void FastLoop::set_coulomb(const VectorXd& f, const VectorXd& eps) {
  if (f.size() != nv_ || eps.size() != nv_) throw std::invalid_argument("coulomb: nv entries");
  coulomb_f_ = f;
  coulomb_eps_ = eps;
}

void FastLoop::set_barrier(const VectorXd& lower, const VectorXd& upper, const VectorXd& k,
                           const VectorXd& margin) {
  if (lower.size() != nv_ || upper.size() != nv_ || k.size() != nv_ || margin.size() != nv_)
    throw std::invalid_argument("barrier: nv entries each");
  bar_lo_ = lower;
  bar_hi_ = upper;
  bar_k_ = k;
  bar_margin_ = margin;
}

void FastLoop::set_spring_saturation(int s, double r0) {
  if (s < 0 || s >= static_cast<int>(spring_r0_.size()))
    throw std::invalid_argument("spring index out of range");
  spring_r0_[s] = r0;
}

void FastLoop::add_image(const ImageBlock& b) {
  if (b.side < 0 || b.side > 1 || b.k != k_ || b.Ks.rows() != b.m || b.Ks.cols() != b.m ||
      b.s_d.size() != b.m || b.cams.empty() || b.cams.size() != b.believed.size())
    throw std::invalid_argument("image spring: side, k, Ks (m, m), s_d (m) and cameras");
  images_.push_back(b);
}

std::vector<VectorXd> FastLoop::end_points(const VectorXd& q) {
  const Model& model = pin_->model;
  Data& data = pin_->data;
  pin::forwardKinematics(model, data, q);
  std::vector<VectorXd> out;
  for (const auto f : pin_->frames)
    out.push_back(pin::updateFramePlacement(model, data, f).translation().head(k_));
  return out;
}

double FastLoop::floor_us(const VectorXd& q, const VectorXd& v, const VectorXd& tau, long n) {
  const Model& model = pin_->model;
  Data& data = pin_->data;
  volatile double sink = 0.0;  // keeps the optimiser from dropping the work
  const auto start = std::chrono::steady_clock::now();
  for (long i = 0; i < n; ++i) {
    pin::computeJointJacobians(model, data, q);
    for (const auto f : pin_->frames) {
      sink += pin::updateFramePlacement(model, data, f).translation()(0);
      pin_->J.setZero();
      pin::getFrameJacobian(model, data, f, pin::LOCAL_WORLD_ALIGNED, pin_->J);
      sink += pin_->J(0, 0);
    }
    sink += pin::aba(model, data, q, v, tau, pin::Convention::WORLD)(0);
  }
  const double us = std::chrono::duration<double, std::micro>(
      std::chrono::steady_clock::now() - start).count();
  return us / static_cast<double>(n);
}

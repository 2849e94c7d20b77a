// Fixed-step integration of the loop: RK4 or semi-implicit Euler on the manifold
// (FastLoop::integrate), exactly like coopreach/integrators.py; the delayed blocks' history;
// the dissipation rate; the scipy right-hand side; many loops in threads. Eigen only.
#include <algorithm>
#include <stdexcept>
#include <thread>

#include "loop.hpp"

void FastLoop::add_delayed(int receiver, int source, int signal, const MatrixXd& G, double T0,
                           const VectorXd& a, const VectorXd& w, const VectorXd& phi,
                           bool modulate, const MatrixXd& H) {
  DelayedBlock b;
  b.receiver = receiver; b.source = source; b.signal = signal; b.G = G; b.H = H;
  b.profile.T0 = T0; b.profile.a = a; b.profile.w = w; b.profile.phi = phi;
  b.modulate = modulate; b.dissipates = H.size() > 0;
  b.zhat = VectorXd::Zero(G.cols());
  if (G.rows() != v_sizes_[receiver] || G.cols() != v_sizes_[source])
    throw std::invalid_argument("delayed block gain shape");
  blocks_.push_back(b);
}

void FastLoop::start_history(const VectorXd& q0, const VectorXd& v0, int order) {
  VectorXd y = VectorXd::Zero(history_width());  // the waves are zero before t = 0
  y.head(2 * nv_) << q0, v0;
  double keep = 0.0;
  for (const auto& b : blocks_)
    keep = std::max(keep, b.profile.T0 + b.profile.a.cwiseAbs().sum());
  for (const auto& w : waves_)
    for (const Profile* p : {&w.left, &w.right})
      keep = std::max(keep, p->T0 + p->a.cwiseAbs().sum());
  history_.reset(y, order, 1.5 * keep + 1e-3);
  past_ = VectorXd::Zero(2 * nv_);
}

void FastLoop::record(double t, const VectorXd& q, const VectorXd& v, const VectorXd& a,
                      const MatrixXd& F) {
  VectorXd y(history_width()), dy(history_width());
  y.head(2 * nv_) << q, v;
  dy.head(2 * nv_) << v, a;
  if (!waves_.empty()) {
    if (F.size()) throw std::logic_error("a wave channel runs fixed-step only");
    wave_signals(t, v, a, y, dy);  // wave.cpp: before this point joins the past
  }
  history_.record(t, y, dy, F);
}

// The dissipation rate at v, with the delayed blocks' received signals of the last
// torque evaluation (the integrators call it right after acceleration at the same state).
// v . D v (+ friction, delayed blocks, energy terms). D v over D's nonzeros, each row summed
// as Eigen's gemv kernel sums it in this build, without its dispatch (damping_product,
// dynamics.cpp; tests/test_lanes_batch.py, tests/test_engine_scalar.py)
double FastLoop::rate(const VectorXd& v) {
  damping_product(v);
  double r = v.dot(Dv_);
  if (coulomb_f_.size())
    for (int j = 0; j < nv_; ++j)
      if (coulomb_f_(j) != 0.0) r += coulomb_f_(j) * v(j) * std::tanh(v(j) / coulomb_eps_(j));
  for (const auto& b : blocks_)
    if (b.dissipates)
      r += -v.segment(v_starts_[b.receiver], v_sizes_[b.receiver]).dot(b.G * b.zhat) +
           0.5 * b.zhat.dot(b.H * b.zhat);
  for (const auto& e : energies_) r += e.rate;  // v . dR/dv at the last torque evaluation
  return r;
}

// Fixed-step run: returns the number of samples filled (stops at a non-finite state).
// stepper.cpp's FixedStepper repeats its undelayed case for the lanes, statement for
// statement (tests/test_lanes_fixed.py: bit for bit); driving run_fixed by it cost a lone
// RK4 run 3 % more time per evaluation (the Panda pair), so it keeps its own loop.
int FastLoop::run_fixed(const VectorXd& q0, const VectorXd& v0, double dt, int every,
                        int n_out, double last_dt, int last_steps, bool rk4, double blowup,
                        RowMatrixXd& Q, RowMatrixXd& V, VectorXd& Dint, double t0,
                        RowMatrixXd* Tau, RowMatrixXd* Live, const VectorXd* times) {
  if (times && times->size() != n_out) throw std::invalid_argument("times: n_out entries");
  if (times) t0 = (*times)(0);
  if (Live) *Live = RowMatrixXd::Constant(n_out, 2 * n_waves(), NAN);
  VectorXd q = q0, v = v0, q2(nv_), q3(nv_), q4(nv_), v2(nv_), v3(nv_), v4(nv_), a1(nv_),
      a2(nv_), a3(nv_), a4(nv_), tmp(nv_), dq(nv_);
  double d = 0.0, t = t0;
  const bool rec = delayed();
  Q.row(0) = q;
  V.row(0) = v;
  Dint(0) = 0.0;
  if (Tau) Tau->row(0) = torques_at(t, q, v).transpose();
  if (Tau && Live && !waves_.empty()) wave_audit(t, v, Live->row(0).data());
  for (int i = 1; i < n_out; ++i) {
    const int steps = (i < n_out - 1) ? every : last_steps;
    const double h = (i < n_out - 1) ? dt : last_dt;
    for (int s = 0; s < steps; ++s) {
      if (rk4) {
        const double h2 = 0.5 * h;
        a1 = acceleration_at(t, q, v);
        const double r1 = rate(v);
        if (rec) record(t, q, v, a1);
        dq = h2 * v;
        integrate(q, dq, q2);
        v2 = v + h2 * a1;
        a2 = acceleration_at(t + h2, q2, v2);
        const double r2 = rate(v2);
        dq = h2 * v2;
        integrate(q, dq, q3);
        v3 = v + h2 * a2;
        a3 = acceleration_at(t + h2, q3, v3);
        const double r3 = rate(v3);
        dq = h * v3;
        integrate(q, dq, q4);
        v4 = v + h * a3;
        a4 = acceleration_at(t + h, q4, v4);
        const double r4 = rate(v4);
        const double w = h / 6.0;
        dq = w * (v + 2.0 * v2 + 2.0 * v3 + v4);
        integrate(q, dq, tmp);
        v = v + w * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        q = tmp;
        d = d + w * (r1 + 2.0 * r2 + 2.0 * r3 + r4);
      } else {
        a1 = acceleration_at(t, q, v);
        if (rec) record(t, q, v, a1);
        v += h * a1;
        dq = h * v;
        integrate(q, dq, tmp);
        q = tmp;
        torques_at(t, q, v);  // the rate reads the received signals at (t, q, v+)
        d = d + h * rate(v);
      }
      t += h;
    }
    if (times) t = (*times)(i);  // the sample's own time (a delay's t - T may meet a kink)
    if (!q.allFinite() || !v.allFinite() || q.cwiseAbs().maxCoeff() >= blowup ||
        v.cwiseAbs().maxCoeff() >= blowup)
      return i;
    Q.row(i) = q;
    V.row(i) = v;
    Dint(i) = d;
    if (Tau) Tau->row(i) = torques_at(t, q, v).transpose();
    if (Tau && Live && !waves_.empty()) wave_audit(t, v, Live->row(i).data());
  }
  return n_out;
}

// scipy right-hand side of y = [q, v, D].
VectorXd FastLoop::rhs(double t, const VectorXd& y) {
  VectorXd dy(2 * nv_ + 1);
  const VectorXd q = y.head(nv_), v = y.segment(nv_, nv_);
  dy.head(nv_) = v;
  dy.segment(nv_, nv_) = acceleration_at(t, q, v);
  dy(2 * nv_) = rate(v);
  return dy;
}

std::vector<FixedRun> run_many_fixed(const std::vector<FastLoop*>& loops,
                                     const std::vector<VectorXd>& q0s,
                                     const std::vector<VectorXd>& v0s, double dt, int every,
                                     int n_out, double last_dt, int last_steps, bool rk4,
                                     double blowup, int threads) {
  const size_t n = loops.size();
  std::vector<FixedRun> out(n);
  for (size_t i = 0; i < n; ++i) {
    out[i].filled = 0;
    out[i].Q = RowMatrixXd::Constant(n_out, loops[i]->nv(), NAN);
    out[i].V = RowMatrixXd::Constant(n_out, loops[i]->nv(), NAN);
    out[i].D = VectorXd::Zero(n_out);
  }
  auto work = [&](size_t start, size_t stride) {
    for (size_t i = start; i < n; i += stride) {
      out[i].filled = loops[i]->run_fixed(q0s[i], v0s[i], dt, every, n_out, last_dt,
                                          last_steps, rk4, blowup, out[i].Q, out[i].V,
                                          out[i].D);
      out[i].status = out[i].filled < n_out ? Status::diverged : Status::ok;
    }
  };
  const size_t T = std::max(1, threads);
  std::vector<std::thread> pool;
  for (size_t t = 1; t < T; ++t) pool.emplace_back(work, t, T);
  work(0, T);
  for (auto& th : pool) th.join();
  return out;
}

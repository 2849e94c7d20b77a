// The wave-variable channel on the engine: coopreach/terms/wave_channel.py's WaveChannel
// (WaveBlock in coopreach/terms/primitives.py), the same arithmetic in the same order.
//     r_L(t) = o_R(t - T_RL(t)),  r_R(t) = o_L(t - T_LR(t))        (history columns)
//     tau_L += -b v_L + c r_L,    tau_R += -b v_R + c S r_R,        c = sqrt(2b)
//     o_L = c v_L - r_L,          o_R = c S v_R - r_R               (recorded each step)
//     V = 1/2 int_{t-T_LR}^t |o_L|^2 + 1/2 int_{t-T_RL}^t |o_R|^2   (Gauss-Legendre per step)
//     supply = 1/2 (Tdot_LR |r_R|^2 + Tdot_RL |r_L|^2)
// The history is read column-wise: History::at and coopreach/history.py's rate_at restricted
// to one wave's columns. Eigen only.
#include <stdexcept>

#include "loop.hpp"

namespace {

// j with t[j] <= tq < t[j + 1] (History::at's search), or -1 for the ends handled by the caller
long segment_of(const History& h, double tq) {
  const size_t j = std::upper_bound(h.t.begin() + h.start, h.t.end(), tq) - h.t.begin();
  return j <= h.start ? -1 : static_cast<long>(j) - 1;
}

// History::at(tq) in columns col .. col + n
void at_columns(const History& h, double tq, int col, int n, VectorXd& out) {
  if (tq <= 0.0 || h.t.empty()) { out = h.y0.segment(col, n); return; }
  if (tq >= h.t.back()) { out = h.y.back().segment(col, n); return; }
  const long j = segment_of(h, tq);
  if (j < 0) { out = h.y[h.start].segment(col, n); return; }
  if (h.dense[j + 1].size()) throw std::logic_error("a wave channel runs fixed-step only");
  const double dt = h.t[j + 1] - h.t[j], s = (tq - h.t[j]) / dt;
  const auto y0 = h.y[j].segment(col, n), y1 = h.y[j + 1].segment(col, n);
  if (h.order == 1) { out = y0 + s * (y1 - y0); return; }
  const double s2 = s * s, s3 = s2 * s;
  out = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * dt * h.dy[j].segment(col, n) +
        (3 * s2 - 2 * s3) * y1 + (s3 - s2) * dt * h.dy[j + 1].segment(col, n);
}

// d/dt of the interpolant at tq in columns col .. col + n (coopreach/history.py rate_at)
void rate_columns(const History& h, double tq, int col, int n, VectorXd& out) {
  if (tq <= 0.0 || h.t.empty()) { out = VectorXd::Zero(n); return; }
  if (tq >= h.t.back()) { out = h.dy.back().segment(col, n); return; }
  const long j = segment_of(h, tq);
  if (j < 0) { out = h.dy[h.start].segment(col, n); return; }
  const double dt = h.t[j + 1] - h.t[j], s = (tq - h.t[j]) / dt;
  const auto y0 = h.y[j].segment(col, n), y1 = h.y[j + 1].segment(col, n);
  if (h.order == 1) { out = (y1 - y0) / dt; return; }
  const double s2 = s * s;
  out = (6 * s2 - 6 * s) * y0 / dt + (3 * s2 - 4 * s + 1) * h.dy[j].segment(col, n) +
        (6 * s - 6 * s2) * y1 / dt + (3 * s2 - 2 * s) * h.dy[j + 1].segment(col, n);
}

// (r_L, r_R): the waves arriving at t
void received(const History& h, const WaveBlock& w, double t, VectorXd& r_l, VectorXd& r_r) {
  const int n = static_cast<int>(w.b.size());
  at_columns(h, t - w.left.T(t), w.offset + n, n, r_l);
  at_columns(h, t - w.right.T(t), w.offset, n, r_r);
}

// 1/2 int_a^b |o|^2 over the past (coopreach/terms/delayed_base.py window_integral): pieces
// cut at the recorded step times inside (a, b) and at 0; o from columns col .. col + n up to
// the last recorded point, then linear from there to o_now at b (the step not yet recorded)
double window(const History& h, const WaveBlock& w, double a, double b, int col,
              const VectorXd& o_now) {
  if (!(b > a)) return 0.0;
  const int n = static_cast<int>(o_now.size());
  std::vector<double> cuts{a, b};
  for (auto it = std::upper_bound(h.t.begin() + h.start, h.t.end(), a);
       it != h.t.end() && *it < b; ++it)
    cuts.push_back(*it);
  if (a < 0.0 && 0.0 < b) cuts.push_back(0.0);
  std::sort(cuts.begin(), cuts.end());
  cuts.erase(std::unique(cuts.begin(), cuts.end()), cuts.end());
  const double t_last = h.t.empty() ? -INFINITY : h.t.back();
  VectorXd o(n), o_last(n);
  if (t_last < b && std::isfinite(t_last)) at_columns(h, t_last, col, n, o_last);
  else o_last = o_now;
  double total = 0.0;
  for (size_t p = 0; p + 1 < cuts.size(); ++p) {
    const double mid = 0.5 * (cuts[p] + cuts[p + 1]), half = 0.5 * (cuts[p + 1] - cuts[p]);
    double sum = 0.0;
    for (int k = 0; k < w.nodes.size(); ++k) {
      const double tt = mid + half * w.nodes(k);
      if (tt <= t_last) at_columns(h, tt, col, n, o);
      else if (std::isfinite(t_last))
        o = o_last + ((tt - t_last) / (b - t_last)) * (o_now - o_last);
      else o = o_now;
      sum += w.weights(k) * (0.5 * o.dot(o));
    }
    total += half * sum;
  }
  return total;
}

}  // namespace

void FastLoop::add_wave(const VectorXd& b, const VectorXd& S, const Profile& left,
                        const Profile& right, const VectorXd& nodes, const VectorXd& weights) {
  const int n = static_cast<int>(b.size());
  if (v_sizes_.size() != 2 || v_sizes_[0] != n || v_sizes_[1] != n || S.size() != n ||
      nodes.size() != weights.size() || nodes.size() == 0)
    throw std::invalid_argument("wave channel: b and S (n each, both arms n joints), nodes");
  if (!(b.array() > 0.0).all()) throw std::invalid_argument("wave channel: b > 0");
  WaveBlock w;
  w.b = b; w.c = (2.0 * b).cwiseSqrt(); w.S = S; w.left = left; w.right = right;
  w.offset = 2 * nv_ + 2 * n * static_cast<int>(waves_.size());
  w.nodes = nodes; w.weights = weights;
  w.r_l = VectorXd::Zero(n); w.r_r = VectorXd::Zero(n);
  waves_.push_back(w);
}

void FastLoop::wave_torques(const VectorXd& v) {
  for (auto& w : waves_) {
    const int n = static_cast<int>(w.b.size());
    received(history_, w, t_, w.r_l, w.r_r);
    tau_.segment(v_starts_[0], n) +=
        -w.b.cwiseProduct(v.segment(v_starts_[0], n)) + w.c.cwiseProduct(w.r_l);
    tau_.segment(v_starts_[1], n) += -w.b.cwiseProduct(v.segment(v_starts_[1], n)) +
                                     w.c.cwiseProduct(w.S).cwiseProduct(w.r_r);
  }
}

void FastLoop::wave_signals(double t, const VectorXd& v, const VectorXd& a, VectorXd& y,
                            VectorXd& dy) {
  VectorXd r_l, r_r, dr_l, dr_r;
  for (const auto& w : waves_) {
    const int n = static_cast<int>(w.b.size()), off = w.offset;
    const double tl = t - w.left.T(t), tr = t - w.right.T(t);
    at_columns(history_, tl, off + n, n, r_l);
    at_columns(history_, tr, off, n, r_r);
    rate_columns(history_, tl, off + n, n, dr_l);
    rate_columns(history_, tr, off, n, dr_r);
    dr_l *= 1.0 - w.left.Tdot(t);
    dr_r *= 1.0 - w.right.Tdot(t);
    const VectorXd cS = w.c.cwiseProduct(w.S);
    y.segment(off, n) = w.c.cwiseProduct(v.segment(v_starts_[0], n)) - r_l;
    y.segment(off + n, n) = cS.cwiseProduct(v.segment(v_starts_[1], n)) - r_r;
    dy.segment(off, n) = w.c.cwiseProduct(a.segment(v_starts_[0], n)) - dr_l;
    dy.segment(off + n, n) = cS.cwiseProduct(a.segment(v_starts_[1], n)) - dr_r;
  }
}

void FastLoop::wave_audit(double t, const VectorXd& v, double* out) {
  VectorXd r_l, r_r;
  for (size_t k = 0; k < waves_.size(); ++k) {
    const WaveBlock& w = waves_[k];
    const int n = static_cast<int>(w.b.size());
    received(history_, w, t, r_l, r_r);
    const VectorXd o_l = w.c.cwiseProduct(v.segment(v_starts_[0], n)) - r_l;
    const VectorXd o_r = w.c.cwiseProduct(w.S).cwiseProduct(v.segment(v_starts_[1], n)) - r_r;
    out[2 * k] = window(history_, w, t - w.right.T(t), t, w.offset, o_l) +
                 window(history_, w, t - w.left.T(t), t, w.offset + n, o_r);
    out[2 * k + 1] = 0.5 * (w.right.Tdot(t) * r_r.dot(r_r) + w.left.Tdot(t) * r_l.dot(r_l));
  }
}

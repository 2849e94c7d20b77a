// Runs batched across SIMD lanes (lanes.hpp): each run is an ask/tell state machine of
// stepper.hpp (Stepper for DOP853/RK45, FixedStepper for RK4/Euler) that asks for an
// evaluation, is told it, and advances to its next request; a lane group of L runs evaluates
// their L requests at once: the lane trig, kinematics (+ gravity) for the L states, then each
// run's controller torque (its FastLoop's own scalar code, reading the lane's kinematics),
// then the lane ABA. A run that finishes or fails leaves its lane to the next queued run.
//
// The steppers are the single runs' own code (FastLoop::run_adaptive drives Stepper too) and
// the lane functions are the generated functions' arithmetic, operation for operation
// (coopreach/codegen/lanes.py), so a run's numbers are those of its single run:
// tests/test_lanes*.py check them bit for bit. One difference: a run's wall time (its budget,
// its stiffness watch) is its share of its lane group's time (Stepper::charge).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <exception>
#include <stdexcept>
#include <thread>

#include "lanes.hpp"
#include "stepper.hpp"

using coopreach_step::FixedStepper;
using coopreach_step::Request;
using coopreach_step::Stepper;

// A thread's lane group: L runs, their requests evaluated together (FastLoop's friend).
class LaneRunner {
 public:
  LaneRunner(const LaneFns& fns, int nv, int n_frames, bool gravity)
      : fns_(fns), L_(fns.kinematics ? fns.width : 1), nv_(nv), frames_(n_frames),
        gravity_(gravity) {
    const size_t L = static_cast<size_t>(L_);
    q_.assign(nv * L, 0.0);
    cs_.assign(2 * nv * L, 0.0);
    for (size_t e = 0; e < static_cast<size_t>(nv) * L; ++e) cs_[e] = 1.0;  // cos 0: idle lanes
    v_.assign(nv * L, 0.0);
    tau_.assign(nv * L, 0.0);
    x_.assign(3 * n_frames * L, 0.0);
    J_.assign(3 * static_cast<size_t>(nv) * n_frames * L, 0.0);
    g_.assign(nv * L, 0.0);
    a_.assign(nv * L, 0.0);
  }
  int width() const { return L_; }

  // Evaluates the requests of the lanes l with loops[l] != nullptr.
  template <class S>
  void evaluate(std::vector<S>& st, const std::vector<FastLoop*>& loops) {
    const int nv = nv_, L = L_;
    if (!fns_.kinematics) {  // each lane's own (scalar) dynamics
      for (int l = 0; l < L; ++l)
        if (loops[l]) scalar(st[l].req, *loops[l]);
      return;
    }
    for (int l = 0; l < L; ++l) {
      if (!loops[l]) continue;
      const Request& s = st[l].req;
      for (int e = 0; e < nv; ++e) q_[e * L + l] = s.q(e);
      if (!fns_.trig) {
        FastLoop& lp = *loops[l];
        lp.gen_trig(s.q);
        for (int e = 0; e < 2 * nv; ++e) cs_[e * L + l] = lp.gen_.cs(e);
      }
    }
    {
      if (fns_.trig) {
        const double* targ[1] = {q_.data()};
        double* tres[1] = {cs_.data()};
        fns_.trig(targ, tres);
      }
      const double* arg[2] = {q_.data(), cs_.data()};
      double* res[2] = {x_.data(), J_.data()};
      fns_.kinematics(arg, res);
      if (gravity_) {
        double* gres[1] = {g_.data()};
        fns_.gravity(arg, gres);
      }
    }
    for (int l = 0; l < L; ++l) {
      if (!loops[l]) continue;
      const Request& s = st[l].req;
      FastLoop& lp = *loops[l];
      GeneratedDynamics& gd = lp.gen_;
      for (long e = 0; e < gd.x.size(); ++e) gd.x(e) = x_[e * L + l];
      double* J = gd.J.data();
      for (long e = 0; e < gd.J.size(); ++e) J[e] = J_[e * L + l];
      if (gravity_)
        for (int e = 0; e < nv; ++e) gd.g(e) = g_[e * L + l];
      lp.t_ = s.t;
      const VectorXd& tau = torques(lp, s.q, s.v);
      for (int e = 0; e < nv; ++e) {
        tau_[e * L + l] = tau(e);
        v_[e * L + l] = s.v(e);
      }
      *s.rate = lp.rate(s.v);  // reads the torque's rates: before the next lane's torque
    }
    bool aba = false;
    for (int l = 0; l < L; ++l) aba = aba || (loops[l] && st[l].req.a);
    if (!aba) return;  // torques and rates only
    {
      const double* arg[4] = {q_.data(), v_.data(), tau_.data(), cs_.data()};
      double* res[1] = {a_.data()};
      fns_.aba(arg, res);
    }
    for (int l = 0; l < L; ++l) {
      double* a = loops[l] ? st[l].req.a : nullptr;
      if (a)
        for (int e = 0; e < nv; ++e) a[e] = a_[e * L + l];
    }
  }

  // tau(t, q, v) of lp from the lane's kinematics (in lp.gen_): FastLoop's own
  // torques_from_kinematics (dynamics.cpp), told not to compute the kinematics again
  static const VectorXd& torques(FastLoop& lp, const VectorXd& q, const VectorXd& v) {
    lp.lane_fed_ = true;
    const VectorXd& tau = lp.torques_from_kinematics(q, v);
    lp.lane_fed_ = false;
    return tau;
  }

 private:
  // the request by the lane's own engine: acceleration_at(t, q, v), then rate(v)
  void scalar(const Request& s, FastLoop& lp) { coopreach_step::answer(s, lp); }
  LaneFns fns_;
  int L_, nv_, frames_;
  bool gravity_;
  std::vector<double> q_, cs_, v_, tau_, x_, J_, g_, a_;
};

namespace {

// The checks shared by the lane runs; sets `gravity` (any loop compensates it) and lowers
// `threads` to 1 when a loop is given twice.
void check_lanes(const char* what, const std::vector<FastLoop*>& loops,
                 const std::vector<VectorXd>& q0s, const std::vector<VectorXd>& v0s,
                 const LaneFns& fns, bool& gravity, int& threads) {
  const std::string w(what);
  const size_t n = loops.size();
  if (q0s.size() != n || v0s.size() != n)
    throw std::invalid_argument(w + ": one q0 and v0 per loop");
  if (fns.width < 1 || fns.width > 16)
    throw std::invalid_argument(w + ": a lane width of 1 to 16");
  if (fns.kinematics && (!fns.gravity || !fns.aba))
    throw std::invalid_argument(w + ": kinematics, gravity and aba, or none");
  std::uintptr_t model = 0;
  gravity = false;
  for (size_t i = 0; i < n; ++i) {
    if (!loops[i]) throw std::invalid_argument(w + ": a loop is None");
    if (loops[i]->delayed())
      throw std::invalid_argument(w + ": delayed loops run one at a time");
    if (q0s[i].size() != loops[i]->nv() || v0s[i].size() != loops[i]->nv())
      throw std::invalid_argument(w + ": q0 and v0 need nv entries");
    if (fns.kinematics) {
      const std::uintptr_t m = loops[i]->generated_address();
      if (m == 0 || (model != 0 && m != model) || loops[i]->nv() != loops[0]->nv())
        throw std::invalid_argument(w + ": the loops of a lane batch need one model's "
                                    "generated dynamics (FastLoop.generated_address)");
      model = m;
    }
    gravity = gravity || loops[i]->compensates_gravity();
  }
  std::vector<FastLoop*> sorted(loops);
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) threads = 1;
}

constexpr int CHARGE_ROUNDS = 8;  // lane rounds between the wall-time charges (~5 us)

// `threads` lane groups run the n runs (S: a stepper with start(k), resume(), done, out, req);
// runs are handed out one at a time, and a run that ends leaves its lane to the next.
template <class S, class Result, class Start>
void lane_pool(const std::vector<FastLoop*>& loops, const LaneFns& fns, bool gravity,
               int threads, std::vector<Result>& out, const Start& start) {
  const size_t n = loops.size();
  if (n == 0) return;
  const int nv = loops[0]->nv();
  const int frames = loops[0]->generated() ? loops[0]->generated_frames() : 0;
  std::atomic<size_t> next{0};
  std::vector<std::exception_ptr> errors(static_cast<size_t>(std::max(1, threads)));
  auto work = [&](size_t worker) {
    try {
      LaneRunner runner(fns, nv, frames, gravity);
      const int L = runner.width();
      std::vector<S> st(L);
      std::vector<FastLoop*> lane(L, nullptr);
      std::vector<size_t> job(L, 0);
      // give lane l the next queued run (or leave it idle), storing the runs that end
      auto refill = [&](int l) {
        lane[l] = nullptr;
        for (size_t k = next++; k < n; k = next++) {
          start(st[l], k);
          st[l].resume();
          if (!st[l].done) {
            job[l] = k;
            lane[l] = loops[k];
            return;
          }
          out[k] = std::move(st[l].out);
        }
      };
      for (int l = 0; l < L; ++l) refill(l);
      // each run's wall time is its share of the group's: every CHARGE_ROUNDS rounds, the
      // time since the last charge split among the lanes then busy (one clock read per
      // CHARGE_ROUNDS rounds instead of one per step and run)
      auto last = coopreach_step::Clock::now();
      int rounds = 0;
      while (std::any_of(lane.begin(), lane.end(), [](FastLoop* p) { return p != nullptr; })) {
        if (++rounds == CHARGE_ROUNDS) {
          rounds = 0;
          const auto now = coopreach_step::Clock::now();
          const int busy = static_cast<int>(
              std::count_if(lane.begin(), lane.end(), [](FastLoop* p) { return p != nullptr; }));
          const double share = std::chrono::duration<double>(now - last).count() / busy;
          last = now;
          for (int l = 0; l < L; ++l)
            if (lane[l]) st[l].charge(share);
        }
        runner.evaluate(st, lane);
        for (int l = 0; l < L; ++l) {
          if (!lane[l]) continue;
          st[l].resume();
          if (st[l].done) {
            out[job[l]] = std::move(st[l].out);
            refill(l);
          }
        }
      }
    } catch (...) {
      errors[worker] = std::current_exception();
      next = n;  // the other threads stop taking runs
    }
  };
  const size_t T = std::min(n, static_cast<size_t>(std::max(1, threads)));
  std::vector<std::thread> pool;
  for (size_t t = 1; t < T; ++t) pool.emplace_back(work, t);
  work(0);
  for (auto& th : pool) th.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace

std::vector<AdaptiveRun> run_lanes_adaptive(const std::vector<FastLoop*>& loops,
                                            const std::vector<VectorXd>& q0s,
                                            const std::vector<VectorXd>& v0s,
                                            const VectorXd& t_out, const std::string& method,
                                            double rtol, double atol, double blowup,
                                            const std::vector<long>& max_evaluations,
                                            const std::vector<double>& max_wall_s,
                                            const LaneFns& fns, int threads) {
  const size_t n = loops.size();
  if (max_evaluations.size() != n || max_wall_s.size() != n)
    throw std::invalid_argument("run_lanes_adaptive: one budget per loop");
  if (method != "DOP853" && method != "RK45")
    throw std::invalid_argument("adaptive method '" + method + "': the engine runs DOP853, RK45");
  if (t_out.size() < 1) throw std::invalid_argument("run_lanes_adaptive: no sample times");
  bool gravity = false;
  check_lanes("run_lanes_adaptive", loops, q0s, v0s, fns, gravity, threads);
  const bool dp5 = method == "RK45";
  std::vector<AdaptiveRun> out(n);
  lane_pool<Stepper>(loops, fns, gravity, threads, out, [&](Stepper& st, size_t k) {
    st.start(q0s[k], v0s[k], &t_out, dp5, rtol, atol, blowup, max_evaluations[k],
             max_wall_s[k]);
  });
  return out;
}

std::vector<FixedRun> run_lanes_fixed(const std::vector<FastLoop*>& loops,
                                      const std::vector<VectorXd>& q0s,
                                      const std::vector<VectorXd>& v0s, double dt, int every,
                                      int n_out, double last_dt, int last_steps, bool rk4,
                                      double blowup, const LaneFns& fns, int threads) {
  if (n_out < 1) throw std::invalid_argument("run_lanes_fixed: no samples");
  bool gravity = false;
  check_lanes("run_lanes_fixed", loops, q0s, v0s, fns, gravity, threads);
  std::vector<FixedRun> out(loops.size());
  lane_pool<FixedStepper>(loops, fns, gravity, threads, out, [&](FixedStepper& st, size_t k) {
    st.start(loops[k], q0s[k], v0s[k], dt, every, n_out, last_dt, last_steps, rk4, blowup);
  });
  return out;
}

// Adaptive integration of the loop in one call: FastLoop::run_adaptive, DOP853 or RK45 with
// its dense output over the sample times, stepped by stepper.cpp's Stepper (scipy's
// initial step, error norm, step-size control and dense output; a delayed loop's past,
// breakpoints and maximum step), and many loops' runs in threads. Eigen only.
#include <algorithm>
#include <atomic>
#include <exception>
#include <limits>
#include <stdexcept>
#include <thread>

#include "loop.hpp"
#include "stepper.hpp"

// The run is a coopreach_step::Stepper (stepper.cpp: the one DOP853/RK45 stepping of the
// engine, a lane group's too) whose every request this loop answers itself, on its own clock.
AdaptiveRun FastLoop::run_adaptive(const VectorXd& q0, const VectorXd& v0, const VectorXd& t_out,
                                   const std::string& method, double rtol, double atol,
                                   double max_step,
                                   const VectorXd& breaks, double blowup, long max_evaluations,
                                   double max_wall_s,
                                   const std::function<void(double)>& progress,
                                   const std::function<bool()>& interrupted) {
  if (method != "DOP853" && method != "RK45")
    throw std::invalid_argument("adaptive method '" + method + "': the engine runs DOP853, RK45");
  coopreach_step::StepperOptions options;
  options.max_step = max_step;
  options.breaks = &breaks;
  options.progress = &progress;
  options.interrupted = &interrupted;
  options.past = delayed() ? this : nullptr;
  options.own_clock = true;
  coopreach_step::Stepper st;
  st.start(q0, v0, &t_out, method == "RK45", rtol, atol, blowup, max_evaluations, max_wall_s,
           options);
  for (st.resume(); !st.done; st.resume()) coopreach_step::answer(st.req, *this);
  return std::move(st.out);
}

// Many loops' adaptive runs in threads: each run is FastLoop::run_adaptive on its own loop
// (its own Pinocchio model and data), so its arithmetic is the single run's, in the same
// order. Runs are handed out one at a time (an atomic counter: a stiff run does not hold up
// the runs queued behind it on its thread). A loop given twice runs on one thread.
std::vector<AdaptiveRun> run_many_adaptive(const std::vector<FastLoop*>& loops,
                                           const std::vector<VectorXd>& q0s,
                                           const std::vector<VectorXd>& v0s,
                                           const VectorXd& t_out, const std::string& method,
                                           double rtol, double atol, double blowup,
                                           const std::vector<long>& max_evaluations,
                                           const std::vector<double>& max_wall_s, int threads) {
  const size_t n = loops.size();
  if (q0s.size() != n || v0s.size() != n || max_evaluations.size() != n ||
      max_wall_s.size() != n)
    throw std::invalid_argument("run_many_adaptive: one q0, v0 and budget per loop");
  if (method != "DOP853" && method != "RK45")
    throw std::invalid_argument("adaptive method '" + method + "': the engine runs DOP853, RK45");
  for (size_t i = 0; i < n; ++i) {
    if (!loops[i]) throw std::invalid_argument("run_many_adaptive: a loop is None");
    if (loops[i]->delayed())
      throw std::invalid_argument("run_many_adaptive: delayed loops run one at a time");
    if (q0s[i].size() != loops[i]->nv() || v0s[i].size() != loops[i]->nv())
      throw std::invalid_argument("run_many_adaptive: q0 and v0 need nv entries");
  }
  std::vector<FastLoop*> sorted(loops);
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) threads = 1;
  std::vector<AdaptiveRun> out(n);
  std::vector<std::exception_ptr> errors(n);
  const VectorXd no_breaks(0);
  const std::function<void(double)> no_progress;
  const std::function<bool()> no_interrupt;  // threads other than Python's main see no signal
  std::atomic<size_t> next{0};
  auto work = [&]() {
    for (size_t i = next++; i < n; i = next++) {
      try {
        out[i] = loops[i]->run_adaptive(q0s[i], v0s[i], t_out, method, rtol, atol,
                                        std::numeric_limits<double>::infinity(), no_breaks,
                                        blowup, max_evaluations[i], max_wall_s[i], no_progress,
                                        no_interrupt);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  const size_t T = std::min(n, static_cast<size_t>(std::max(1, threads)));
  std::vector<std::thread> pool;
  for (size_t t = 1; t < T; ++t) pool.emplace_back(work);
  work();
  for (auto& th : pool) th.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
  return out;
}

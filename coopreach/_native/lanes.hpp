// Runs batched across SIMD lanes (lanes.cpp; coopreach/codegen/lanes.py): adaptive runs of
// loops of one model whose right-hand sides are evaluated L at a time by the lane versions
// of the generated kinematics, gravity and ABA (inputs and outputs interleaved by lane,
// entry e of lane l at [e * L + l]). Each run keeps its own DOP853/RK45 step, rejections,
// dense output, budget and status, stepped by the ask/tell state machine that
// FastLoop::run_adaptive drives too (stepper.hpp's Stepper). Eigen only (compiled in
// integration.cpp).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "loop.hpp"

// A lane function of coopreach/codegen/lanes.py: f(arg, res), arg[i] and res[o] the
// interleaved inputs and outputs (numel * L doubles each).
using LaneFn = void (*)(const double** arg, double** res);

// The lane versions of a model's kinematics(q, cs), gravity(q, cs) and aba(q, v, tau, cs),
// L lanes each (1 <= L <= 16); kinematics == 0: no lane functions, every lane evaluates
// FastLoop::acceleration_at (its scalar generated or native dynamics). trig(q) -> cs, the
// engine's sin_cos over the lanes (or 0: each lane's FastLoop computes its cs).
struct LaneFns {
  LaneFn kinematics = nullptr, gravity = nullptr, aba = nullptr, trig = nullptr;
  int width = 4;
};

// Undelayed adaptive runs (as run_many_adaptive: one FastLoop, q0, v0 and budget per run),
// `threads` lane groups of fns.width lanes each, runs handed out one at a time. The loops of
// a group with lane functions must share one model's generated dynamics
// (FastLoop::generated_address); a loop given twice runs on one thread.
std::vector<AdaptiveRun> run_lanes_adaptive(const std::vector<FastLoop*>& loops,
                                            const std::vector<VectorXd>& q0s,
                                            const std::vector<VectorXd>& v0s,
                                            const VectorXd& t_out, const std::string& method,
                                            double rtol, double atol, double blowup,
                                            const std::vector<long>& max_evaluations,
                                            const std::vector<double>& max_wall_s,
                                            const LaneFns& fns, int threads);

// Undelayed fixed-step runs (as run_many_fixed: RK4 or semi-implicit Euler, one FastLoop,
// q0 and v0 per run), their evaluations fns.width at a time, as run_lanes_adaptive's.
std::vector<FixedRun> run_lanes_fixed(const std::vector<FastLoop*>& loops,
                                      const std::vector<VectorXd>& q0s,
                                      const std::vector<VectorXd>& v0s, double dt, int every,
                                      int n_out, double last_dt, int last_steps, bool rk4,
                                      double blowup, const LaneFns& fns, int threads);

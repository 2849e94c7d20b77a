// Generated dynamics (coopreach/codegen): a robot's kinematics, gravity, ABA and energies
// compiled from CasADi's C of coopreach/codegen/symbolic.py and called by address instead
// of Pinocchio's templates (FastLoop::set_generated; generated.cpp). Eigen only.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

// One generated function, by its CasADi C convention (casadi_int = long long: checked in
// coopreach/sym/codegen.py), with the work arrays of its f_work sizes.
struct GeneratedFn {
  int (*fn)(const double** arg, double** res, long long* iw, double* w, int mem) = nullptr;
  std::vector<const double*> arg;
  std::vector<double*> res;
  std::vector<long long> iw;
  std::vector<double> w;
  void setup(std::uintptr_t address, const std::vector<long>& work);
  // fn(arg) -> res; false when the function reported an error
  bool call() { return fn(arg.data(), res.data(), iw.data(), w.data(), 0) == 0; }
};

// cs = [cos q; sin q] (the engine's, once per state); kinematics(q, cs) -> (x: each end
// frame's point (3), J: its LOCAL_WORLD_ALIGNED translational Jacobian (3, nv), side by
// side); gravity(q, cs) -> g (nv);
// aba(q, v, tau, cs) -> a (nv); energies(q, v, cs) -> (K, P): each arm's kinetic energy
// 1/2 v_i^T M_ii v_i and gravity potential (the diagnostics').
struct GeneratedDynamics {
  bool on = false;
  GeneratedFn kinematics, gravity, aba, energies;
  Eigen::VectorXd x, cs, g, a;
  Eigen::MatrixXd J;  // (3, nv * frames), column-major as CasADi writes it
};

// An end frame at the kinematics of the last evaluation: its point x (3) and its
// LOCAL_WORLD_ALIGNED Jacobian J (rows 0-2 translational; nv columns), in Pinocchio's data
// or the generated outputs (FastLoop::end_frame, dynamics.cpp).
struct FrameView {
  Eigen::Map<const Eigen::Vector3d> x;
  Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>> J;
};

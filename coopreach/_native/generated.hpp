// Generated dynamics (coopreach/codegen): a robot's kinematics, gravity and ABA compiled
// from CasADi's C of coopreach/codegen/symbolic.py and called by address instead of
// Pinocchio's templates (FastLoop::set_generated; generated.cpp). Eigen only.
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
  // fn(args) -> res; false when the function reported an error
  bool call() { return fn(arg.data(), res.data(), iw.data(), w.data(), 0) == 0; }
};

// kinematics(q) -> (oMi of the end frames' parent joints, 12 each; data.J (6, nv));
// gravity(q) -> g (nv); aba(q, v, tau) -> a (nv); energies(q, v) -> (K, P) per arm (the
// diagnostics' kinetic energy 1/2 v_i^T M_ii v_i and gravity potential).
struct GeneratedDynamics {
  bool on = false;
  GeneratedFn kinematics, gravity, aba, energies;
  std::vector<int> frame_joints;  // the joints whose oMi kinematics returns
  Eigen::VectorXd oMi, g, a;
  Eigen::MatrixXd J;              // (6, nv), column-major as CasADi writes it
};

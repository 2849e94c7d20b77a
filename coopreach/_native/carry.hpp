// coopreach's compiled closed chain: two arms and the object they hold (coopreach/carry/).
//
// The chain is Pinocchio's model of both arms plus the object's joint (planar for a pinned
// bar, free flyer for a welded box), closed by two rigid constraints and integrated with
// Pinocchio's constraint dynamics (Baumgarte correction, proximal solver), exactly as
// coopreach/carry/chain.py's ClosedChain builds it. The carrying controller's torques are
// the primitives of coopreach/carry/primitives.py plus the linear joint block, task springs
// and gravity blocks of coopreach/terms/primitives.py. Only carry.cpp includes Pinocchio;
// this header sees Eigen alone (the bindings include it).
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "loop.hpp"

// What a run records at each output sample (rows), besides Q, V and the dissipation D.
struct CarryRun {
  int filled = 0;        // samples filled (stops at a non-finite state)
  Status status = Status::ok;  // ok, or diverged (a non-finite state)
  RowMatrixXd Q, V;      // (N, nq), (N, nv)
  VectorXd D;            // dissipated energy [J]
  RowMatrixXd Lam;       // (N, 2 d) lambda at the sample (object on each hand, constraint frame)
  RowMatrixXd F;         // (N, 12) each hand's wrench on the object, world axes [N, N m]
  RowMatrixXd X;         // (N, 6) the hand points (left, right), world frame [m]
  RowMatrixXd Xo;        // (N, 3) the object's centre of mass, world frame [m]
  RowMatrixXd Pot;       // (N, 2) each arm's gravity potential (DualArm.gravity_potentials) [J]
  RowMatrixXd Drift;     // (N, 2) largest hand-to-grasp distance [m], weld rotation [rad]
  VectorXd E;            // (N,) kinetic + gravity potential energy of arms and object [J]
  VectorXd Power;        // (N,) lambda^T J_c v [W]
};

// The engine's description of a closed chain (CarryChain's constructor), filled by name
// (coopreach/sim/carry_engine.py chain_spec). A field left at its default is missing:
// check_chain_spec (carry.cpp) names it. The chain holds two arms; nv: the arms' joints.
struct ChainSpec {
  std::vector<JointSpec> arms;  // the arms' revolute joints (nv), each after its parent
  std::string object_joint;     // "planar" (a pinned bar) or "free_flyer" (a welded box)
  Eigen::Matrix4d object_placement = Eigen::Matrix4d::Constant(NAN);  // its joint, in the world
  double object_mass = NAN;                                          // [kg]
  Eigen::Vector3d object_lever = Eigen::Vector3d::Constant(NAN);     // its centre [m]
  Eigen::Matrix3d object_inertia = Eigen::Matrix3d::Constant(NAN);   // at the centre [kg m^2]
  Eigen::Vector3d gravity = Eigen::Vector3d::Constant(NAN);          // [m/s^2], world frame
  VectorXd armature;                          // (nv of the chain: arms and object) [kg m^2]
  std::vector<int> hand_parents;              // (2,) each hand frame's parent joint
  std::vector<Eigen::Matrix4d> hand_placements;   // (2,) each hand frame in its parent
  std::vector<Eigen::Matrix4d> grasp_placements;  // (2,) each grasp frame on the object
  std::vector<int> arm_roots;                 // (2,) each arm's first joint
  double baumgarte_Kp = NAN, baumgarte_Kd = NAN;  // the constraints' correction [1/s^2], [1/s]
  double accuracy = NAN, mu = NAN;            // the proximal solver's accuracy and mu
  int max_iter = 0;                           // its iterations at most
  std::vector<int> v_starts, v_sizes;         // (2,) each arm's velocity slice
  int task_dim = 0;                           // k: 2 (planar) or 3
};

// carry.cpp: throws std::invalid_argument naming the first field missing or out of range.
void check_chain_spec(const ChainSpec& spec);

struct CarryPin;  // carry.cpp: Pinocchio's model, data, constraints and work arrays

class CarryChain {
 public:
  // arms: the arms' revolute joints (as FastLoop's); the object joint is appended under the
  // world at object_placement; hands: each arm's end frame (parent joint, placement); grasps:
  // the grasp frames on the object; arm_roots: each arm's first joint (its potential).
  explicit CarryChain(const ChainSpec& spec);
  ~CarryChain();
  CarryChain(const CarryChain&) = delete;
  CarryChain& operator=(const CarryChain&) = delete;

  // the controller's primitives (the arms' nv_arms coordinates; hands: 2 k stacked)
  void set_linear(const MatrixXd& A, const MatrixXd& B, const VectorXd& c, const MatrixXd& D);
  void add_spring(int side, const MatrixXd& Kp, const VectorXd& x_d, double r0);
  void set_gravity(int side);
  void set_hands(const MatrixXd& K, const MatrixXd& D, const VectorXd& c);
  void set_squeeze(double force);
  void add_orientation(int side, double Ko, double Do, const Eigen::Matrix3d& R_d);

  int nq() const { return nq_; }
  int nv() const { return nv_; }
  int nv_arms() const { return nv_arms_; }
  int constraint_dim() const { return cdim_; }

  // tau (nv_arms) of the controller at the chain state (q, v); also sets the rate
  const VectorXd& torques(const VectorXd& q, const VectorXd& v);
  double rate() const { return rate_; }
  // a (nv) of the chain under the controller; lambda() after it
  const VectorXd& acceleration(const VectorXd& q, const VectorXd& v);
  const VectorXd& lambda() const { return lam_; }
  int solver_iterations() const { return iters_; }
  void integrate(const VectorXd& q, const VectorXd& dq, VectorXd& q_out) const;
  // simulate_carry's run: Lie-group RK4 steps of dt (coopreach/carry/lie_rk4.py), a sample
  // every `every` steps, n_out samples
  CarryRun run(const VectorXd& q0, const VectorXd& v0, double dt, int every, int n_out);
  long evaluations() const { return evaluations_; }

 private:
  void sample(double t, const VectorXd& q, const VectorXd& v, CarryRun& out, int row);
  std::unique_ptr<CarryPin> pin_;
  bool planar_;
  int nq_ = 0, nv_ = 0, nq_arms_ = 0, nv_arms_ = 0, k_, cdim_;
  std::vector<int> v_starts_, v_sizes_, arm_roots_;
  // controller
  MatrixXd A_, B_, Dlin_;
  VectorXd c_;
  std::vector<int> spring_arms_;
  std::vector<MatrixXd> spring_Kp_;
  std::vector<VectorXd> spring_xd_;
  std::vector<double> spring_r0_;
  bool gravity_[2] = {false, false};
  MatrixXd Kh_, Dh_;
  VectorXd ch_;
  bool hands_ = false;
  double squeeze_ = 0.0;
  std::vector<int> or_side_;
  std::vector<double> or_Ko_, or_Do_;
  std::vector<Eigen::Matrix3d> or_Rd_;
  // work
  VectorXd tau_arms_, tau_, a_, lam_, x_, xdot_, f_, Dv_;
  double rate_ = 0.0;
  int iters_ = 0;
  long evaluations_ = 0;
};

// The engine's Lie-group RK4 step alone, on a rigid body (mass, lever, inertia at the lever)
// on a free flyer under gravity: (q, v) after n_steps steps of dt from (q0 (7), v0 (6)).
std::pair<VectorXd, VectorXd> lie_rk4_free_body(double mass, const Eigen::Vector3d& lever,
                                                const Eigen::Matrix3d& inertia,
                                                const Eigen::Vector3d& gravity,
                                                const VectorXd& q0, const VectorXd& v0,
                                                double dt, int n_steps);

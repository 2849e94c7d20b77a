// The engine's generated dynamics (generated.hpp): the end frames' points and Jacobians,
// the gravity, ABA and the diagnostics' energies from generated C in place of Pinocchio's.
// Eigen only: compiled within integration.cpp (setup.py, EIGEN_ONLY).
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "loop.hpp"

namespace {

// sin x and cos x to within 2e-16 (|x| < 1e6; beyond, the C library's): x = n pi/2 + r by a
// three-part Cody-Waite reduction (each part's leading 33 bits, so n P1 and n P2 are exact),
// then fdlibm's minimax kernels on |r| <= pi/4. Measured against long double on 2e5 points
// of |x| < 1e4: 1.7e-16 at most (the C library's sincos: 0.6e-16); it takes ~a third of
// sincos's time here, and the engine calls it for every joint at every evaluation.
constexpr double TWO_OVER_PI = 0.63661977236758134308;
constexpr double PIO2_1 = 1.5707963267341256, PIO2_2 = 6.077100506303966e-11,
                 PIO2_3 = 2.0222662487959506e-21;
constexpr double ROUND = 6755399441055744.0;  // 1.5 2^52: x + ROUND - ROUND rounds x

// The reduction and the two kernels, for one double or (sin_cos2) a pair in the lanes of a
// vector: the same operations in the same order, hence the same bits in either form.
template <class T>
inline void sin_cos_kernels(T x, T& t, T& sr, T& cr) {
  t = x * TWO_OVER_PI + ROUND;  // n + ROUND: n's low bits are those of t's mantissa
  const T n = t - ROUND;
  const T r = ((x - n * PIO2_1) - n * PIO2_2) - n * PIO2_3;
  const T z = r * r;
  sr = r + r * z * (-1.66666666666666324348e-01 +
                    z * (8.33333333332248946124e-03 +
                         z * (-1.98412698298579493134e-04 +
                              z * (2.75573137070700676789e-06 +
                                   z * (-2.50507602534068634195e-08 +
                                        z * 1.58969099521155010221e-10)))));
  cr = 1.0 - 0.5 * z + z * z * (4.16666666666666019037e-02 +
                                z * (-1.38888888888741095749e-03 +
                                     z * (2.48015872894767294178e-05 +
                                          z * (-2.75573143513906633035e-07 +
                                               z * (2.08757232129817482790e-09 +
                                                    z * -1.13596475577881948265e-11)))));
}

inline void sin_cos(double x, double* s, double* c) {
  if (!(std::abs(x) < 1e6)) {
    ::sincos(x, s, c);
    return;
  }
  double t, sr, cr;
  sin_cos_kernels(x, t, sr, cr);
  switch (static_cast<long long>(t - ROUND) & 3) {
    case 0: *s = sr; *c = cr; break;
    case 1: *s = cr; *c = -sr; break;
    case 2: *s = -sr; *c = -cr; break;
    default: *s = -cr; *c = sr; break;
  }
}

#if defined(__GNUC__)  // GCC and Clang: their vector extensions (SSE2 lanes on x86-64)
#define COOPREACH_SIN_COS2 1
using Double2 = double __attribute__((vector_size(16)));
using Bits2 = unsigned long long __attribute__((vector_size(16)));

// sin and cos of x[0] and x[1] (|x| < 1e6 each) into s[0..1] and c[0..1]: sin_cos's bits, two
// at a time. The quadrant n & 3 is read from t's low mantissa bits (t = n + 1.5 2^52, so they
// are n's two's complement), and selected without a branch: odd quadrants swap sin and cos
// (cos takes -sin), quadrants 2 and 3 flip both signs.
inline void sin_cos2(const double* x, double* s, double* c) {
  Double2 xv, t, sr, cr;
  std::memcpy(&xv, x, sizeof xv);
  sin_cos_kernels(xv, t, sr, cr);
  const Bits2 quadrant = (Bits2)t & 3u;  // a vector cast keeps the bits
  const Bits2 odd = -(quadrant & 1u);       // all ones in the odd lanes
  const Bits2 flip = (quadrant & 2u) << 62;  // the sign bit in quadrants 2 and 3
  const Bits2 sign = {1ull << 63, 1ull << 63};
  const Bits2 sb = (Bits2)sr, cb = (Bits2)cr;
  const Bits2 s_out = ((cb & odd) | (sb & ~odd)) ^ flip;
  const Bits2 c_out = (((sb ^ sign) & odd) | (cb & ~odd)) ^ flip;
  std::memcpy(s, &s_out, sizeof s_out);
  std::memcpy(c, &c_out, sizeof c_out);
}
#endif

}  // namespace

void GeneratedFn::setup(std::uintptr_t address, const std::vector<long>& work) {
  if (address == 0 || work.size() != 4)
    throw std::invalid_argument("generated function: an address and its four work sizes");
  fn = reinterpret_cast<decltype(fn)>(address);
  arg.assign(std::max<long>(work[0], 4), nullptr);
  res.assign(std::max<long>(work[1], 3), nullptr);
  iw.assign(std::max<long>(work[2], 1), 0);
  w.assign(std::max<long>(work[3], 1), 0.0);
}

void FastLoop::set_generated(std::uintptr_t kinematics, const std::vector<long>& kin_work,
                             std::uintptr_t gravity, const std::vector<long>& grav_work,
                             std::uintptr_t aba, const std::vector<long>& aba_work,
                             std::uintptr_t energies, const std::vector<long>& energies_work,
                             int n_frames) {
  if (n_frames < 2 || static_cast<size_t>(n_frames) != v_starts_.size())
    throw std::invalid_argument("generated dynamics: one end frame per arm (2 or more arms)");
  GeneratedDynamics& gd = gen_;
  gd.kinematics.setup(kinematics, kin_work);
  gd.gravity.setup(gravity, grav_work);
  gd.aba.setup(aba, aba_work);
  gd.energies.setup(energies, energies_work);
  gd.x = VectorXd::Zero(3 * n_frames);
  gd.J = MatrixXd::Zero(3, static_cast<long>(nv_) * n_frames);
  gd.cs = VectorXd::Zero(2 * nv_);
  gd.g = VectorXd::Zero(nv_);
  gd.a = VectorXd::Zero(nv_);
  gd.on = true;
}

void FastLoop::clear_generated() { gen_.on = false; }

// cos q and sin q (sin_cos) into gen_.cs
void FastLoop::gen_trig(const VectorXd& q) {
  GeneratedDynamics& gd = gen_;
  const double* x = q.data();
  double* c = gd.cs.data();
  double* s = c + nv_;
  int j = 0;
#ifdef COOPREACH_SIN_COS2
  for (; j + 1 < nv_; j += 2) {  // two joints per call; a pair out of range joint by joint
    if (std::abs(x[j]) < 1e6 && std::abs(x[j + 1]) < 1e6) {
      sin_cos2(x + j, s + j, c + j);
    } else {
      sin_cos(x[j], s + j, c + j);
      sin_cos(x[j + 1], s + j + 1, c + j + 1);
    }
  }
#endif
  for (; j < nv_; ++j) sin_cos(x[j], s + j, c + j);
}

// cos q and sin q, then the end frames' points and Jacobians at q
void FastLoop::gen_kinematics(const VectorXd& q) {
  GeneratedDynamics& gd = gen_;
  gen_trig(q);
  gd.kinematics.arg[0] = q.data();
  gd.kinematics.arg[1] = gd.cs.data();
  gd.kinematics.res[0] = gd.x.data();
  gd.kinematics.res[1] = gd.J.data();
  if (!gd.kinematics.call()) {
    gd.x.setConstant(NAN);
    gd.J.setConstant(NAN);
  }
}

// after gen_kinematics at the same q
const VectorXd& FastLoop::gen_gravity(const VectorXd& q) {
  GeneratedDynamics& gd = gen_;
  if (lane_fed_) return gd.g;  // lanes.cpp computed it with the lane's kinematics
  gd.gravity.arg[0] = q.data();
  gd.gravity.arg[1] = gd.cs.data();
  gd.gravity.res[0] = gd.g.data();
  if (!gd.gravity.call()) gd.g.setConstant(NAN);
  return gd.g;
}

// after gen_kinematics at the same q
const VectorXd& FastLoop::gen_aba(const VectorXd& q, const VectorXd& v, const VectorXd& tau) {
  GeneratedDynamics& gd = gen_;
  gd.aba.arg[0] = q.data();
  gd.aba.arg[1] = v.data();
  gd.aba.arg[2] = tau.data();
  gd.aba.arg[3] = gd.cs.data();
  gd.aba.res[0] = gd.a.data();
  if (!gd.aba.call()) gd.a.setConstant(NAN);
  return gd.a;
}

// each arm's kinetic energy K[i] and gravity potential P[i] at (q, v), after gen_kinematics
void FastLoop::gen_energies(const VectorXd& q, const VectorXd& v, double* K, double* P) {
  GeneratedDynamics& gd = gen_;
  gd.energies.arg[0] = q.data();
  gd.energies.arg[1] = v.data();
  gd.energies.arg[2] = gd.cs.data();
  gd.energies.res[0] = K;
  gd.energies.res[1] = P;
  if (!gd.energies.call())
    for (size_t i = 0; i < v_starts_.size(); ++i) K[i] = P[i] = NAN;
}

// coopreach._fastloop: the Python bindings of the compiled closed loop (pybind11, Eigen).
#include <pybind11/eigen.h>
#include <pybind11/native_enum.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "carry_bindings.hpp"
#include "lanes.hpp"
#include "loop.hpp"

namespace py = pybind11;

namespace {

// A result's array as a writable NumPy view into the result object (which it keeps alive).
template <class C, class M>
auto view(M C::*pm) {
  return [pm](C& c) -> Eigen::Ref<M> { return c.*pm; };
}

std::vector<FixedRun> run_many(std::vector<FastLoop*> loops, const std::vector<VectorXd>& q0s,
                               const std::vector<VectorXd>& v0s, double dt, int every,
                               int n_out, double last_dt, int last_steps, bool rk4,
                               double blowup, int threads) {
  py::gil_scoped_release release;
  return run_many_fixed(loops, q0s, v0s, dt, every, n_out, last_dt, last_steps, rk4, blowup,
                        threads);
}

// Polled by the long runs with the GIL released: SIGTERM, SIGINT and the other signals'
// Python handlers run here (in the main thread; elsewhere this is false); a handler that
// raises leaves its exception set, the run stops and the binding raises it.
bool python_signals() {
  py::gil_scoped_acquire acquire;
  return PyErr_CheckSignals() != 0;
}

std::vector<AdaptiveRun> run_many_adaptive_py(
    std::vector<FastLoop*> loops, const std::vector<VectorXd>& q0s,
    const std::vector<VectorXd>& v0s, const VectorXd& t_out, const std::string& method,
    double rtol, double atol, double blowup, const std::vector<long>& max_evaluations,
    const std::vector<double>& max_wall_s, int threads) {
  py::gil_scoped_release release;
  return run_many_adaptive(loops, q0s, v0s, t_out, method, rtol, atol, blowup,
                           max_evaluations, max_wall_s, threads);
}

// run_lanes_adaptive (lanes.hpp) with the GIL released; kinematics == 0: no lane functions
std::vector<AdaptiveRun> run_lanes_adaptive_py(
    std::vector<FastLoop*> loops, const std::vector<VectorXd>& q0s,
    const std::vector<VectorXd>& v0s, const VectorXd& t_out, const std::string& method,
    double rtol, double atol, double blowup, const std::vector<long>& max_evaluations,
    const std::vector<double>& max_wall_s, std::uintptr_t kinematics, std::uintptr_t gravity,
    std::uintptr_t aba, std::uintptr_t trig, int width, int threads) {
  LaneFns fns;
  fns.trig = reinterpret_cast<LaneFn>(trig);
  fns.kinematics = reinterpret_cast<LaneFn>(kinematics);
  fns.gravity = reinterpret_cast<LaneFn>(gravity);
  fns.aba = reinterpret_cast<LaneFn>(aba);
  fns.width = width;
  py::gil_scoped_release release;
  return run_lanes_adaptive(loops, q0s, v0s, t_out, method, rtol, atol, blowup,
                            max_evaluations, max_wall_s, fns, threads);
}

// run_lanes_fixed (lanes.hpp) with the GIL released; kinematics == 0: no lane functions
std::vector<FixedRun> run_lanes_fixed_py(std::vector<FastLoop*> loops,
                                         const std::vector<VectorXd>& q0s,
                                         const std::vector<VectorXd>& v0s, double dt,
                                         int every, int n_out, double last_dt, int last_steps,
                                         bool rk4, double blowup, std::uintptr_t kinematics,
                                         std::uintptr_t gravity, std::uintptr_t aba,
                                         std::uintptr_t trig, int width, int threads) {
  LaneFns fns;
  fns.kinematics = reinterpret_cast<LaneFn>(kinematics);
  fns.gravity = reinterpret_cast<LaneFn>(gravity);
  fns.aba = reinterpret_cast<LaneFn>(aba);
  fns.trig = reinterpret_cast<LaneFn>(trig);
  fns.width = width;
  py::gil_scoped_release release;
  return run_lanes_fixed(loops, q0s, v0s, dt, every, n_out, last_dt, last_steps, rk4, blowup,
                         fns, threads);
}

// A fixed-step run of s into a fresh FixedRun (Tau and Live with `delayed`).
FixedRun fixed_run(FastLoop& s, double t0, const VectorXd& q0, const VectorXd& v0, double dt,
                   int every, int n_out, double last_dt, int last_steps, bool rk4,
                   double blowup, bool delayed, const VectorXd& times) {
  FixedRun r;
  r.Q = RowMatrixXd::Constant(n_out, s.nv(), NAN);
  r.V = r.Q;
  r.D = VectorXd::Zero(n_out);
  if (delayed) r.Tau = r.Q;
  {
    py::gil_scoped_release release;
    r.filled = s.run_fixed(q0, v0, dt, every, n_out, last_dt, last_steps, rk4, blowup, r.Q,
                           r.V, r.D, t0, delayed ? &r.Tau : nullptr,
                           delayed ? &r.Live : nullptr,
                           delayed && times.size() ? &times : nullptr);
  }
  r.status = r.filled < n_out ? Status::diverged : Status::ok;
  return r;
}

void bind_results(py::module_& m) {
  py::native_enum<Status>(m, "Status", "enum.Enum",
                          "What a run of the engine ended with (every result's status).")
      .value("ok", Status::ok, "done: every sample filled")
      .value("diverged", Status::diverged, "a non-finite or blown-up state (at t_bad)")
      .value("over_evaluations", Status::over_evaluations, "over the evaluation budget")
      .value("over_wall_time", Status::over_wall_time, "over the wall-time budget")
      .value("interrupted", Status::interrupted,
             "a signal (SIGINT, SIGTERM) stopped it: the binding raises its exception")
      .value("stiff", Status::stiff,
             "too stiff: the evaluations projected at its pace are over the budget")
      .value("invisible", Status::invisible,
             "sampled run: a camera frame missed an end point")
      .finalize();
  py::class_<AdaptiveRun>(m, "AdaptiveRun", "An adaptive run's result (run_adaptive).")
      .def_readonly("filled", &AdaptiveRun::filled, "samples filled")
      .def_readonly("status", &AdaptiveRun::status, "Status: ok, diverged, over_evaluations, "
                    "over_wall_time or stiff")
      .def_readonly("t_bad", &AdaptiveRun::t_bad, "time of the divergence [s] (else NaN)")
      .def_readonly("t_reached", &AdaptiveRun::t_reached, "the last accepted step's time [s]")
      .def_readonly("evaluations", &AdaptiveRun::evaluations, "right-hand-side evaluations")
      .def_readonly("steps", &AdaptiveRun::steps, "accepted steps")
      .def_readonly("rejected", &AdaptiveRun::rejected, "rejected steps")
      .def_readonly("projected", &AdaptiveRun::projected,
                    "stiff: the evaluations the run would need at its last pace")
      .def_readonly("h_mean", &AdaptiveRun::h_mean,
                    "stiff: the mean accepted step of the last window [s]")
      .def_property_readonly("Q", view(&AdaptiveRun::Q), "(N, nv) q at the samples [rad]")
      .def_property_readonly("V", view(&AdaptiveRun::V), "(N, nv) v at the samples [rad/s]")
      .def_property_readonly("D", view(&AdaptiveRun::D),
                             "(N,) the dissipation integral at the samples [J]")
      .def_property_readonly("tau", view(&AdaptiveRun::Tau),
                             "(N, nv) the torque at the samples [N m]; delayed loops only");
  py::class_<FixedRun>(m, "FixedRun", "A fixed-step run's result (run_fixed, run_many).")
      .def_readonly("filled", &FixedRun::filled, "samples filled")
      .def_readonly("status", &FixedRun::status, "Status: ok or diverged")
      .def_property_readonly("Q", view(&FixedRun::Q), "(N, nv) q at the samples [rad]")
      .def_property_readonly("V", view(&FixedRun::V), "(N, nv) v at the samples [rad/s]")
      .def_property_readonly("D", view(&FixedRun::D),
                             "(N,) the dissipation integral at the samples [J]")
      .def_property_readonly("tau", view(&FixedRun::Tau),
                             "(N, nv) the torque at the samples [N m] (run_fixed_at only)")
      .def_property_readonly("live", view(&FixedRun::Live),
                             "(N, 2 waves) each wave channel's storage [J] and supply [W] "
                             "(run_fixed_at only)");
  py::class_<SampledAdvance>(m, "SampledAdvance", "What SampledRun.advance stopped at.")
      .def_readonly("status", &SampledAdvance::status, "Status: ok, diverged or invisible")
      .def_readonly("sample", &SampledAdvance::sample,
                    "the sample k whose period diverged or whose frame missed a point; -1");
  py::class_<SampledState>(m, "SampledState", "A sampled run's state between calls.")
      .def_property_readonly("q", view(&SampledState::q), "(nv,) the plant's q [rad]")
      .def_property_readonly("v", view(&SampledState::v), "(nv,) the plant's v [rad/s]")
      .def_property_readonly("held", view(&SampledState::held),
                             "(nv,) the held torque [N m]")
      .def_property_readonly("pending", view(&SampledState::pending),
                    "(nv,) the torque computed, applied next period [N m]")
      .def_property_readonly("v_estimate", view(&SampledState::v_est),
                             "(nv,) the velocity estimate [rad/s]")
      .def_property_readonly("q_prev", view(&SampledState::q_prev),
                             "(nv,) the last encoder reading [rad]")
      .def_readonly("has_prev", &SampledState::has_prev, "whether q_prev was read")
      .def_readonly("dissipated", &SampledState::dissipated, "the dissipated energy [J]")
      .def_readonly("injected", &SampledState::injected, "the injected work [J]")
      .def_readonly("steps", &SampledState::steps, "controller calls")
      .def_readonly("clipped_samples", &SampledState::clipped_samples,
                    "calls with any joint clipped")
      .def_property_readonly("clipped", view(&SampledState::clipped),
                             "(nv,) calls clipped, per joint")
      .def_readonly("frames", &SampledState::n_frames, "camera frames exposed")
      .def_readonly("invisible_at", &SampledState::invisible_at,
                    "the sample whose frame missed a point, or -1");
}

#define FIELD(name, doc) .def_readwrite(#name, &EngineSpec::name, doc)

void bind_spec(py::module_& m) {
  py::class_<JointSpec>(m, "JointSpec", "One revolute joint of the engine's model.")
      .def(py::init<>())
      .def(py::init([](int parent, const std::string& axis, const Eigen::Matrix4d& placement,
                       double mass, const Eigen::Vector3d& lever,
                       const Eigen::Matrix3d& inertia, const std::string& name) {
             if (axis.size() != 1)
               throw std::invalid_argument("JointSpec.axis: 'x', 'y' or 'z'");
             return JointSpec{parent, axis[0], placement, mass, lever, inertia, name};
           }),
           py::kw_only(), py::arg("parent"), py::arg("axis"), py::arg("placement"),
           py::arg("mass"), py::arg("lever"), py::arg("inertia"), py::arg("name"))
      .def_readwrite("parent", &JointSpec::parent,
                     "int: the parent joint's index (0: the world), before this joint")
      .def_property("axis", [](const JointSpec& j) { return std::string(1, j.axis); },
                    [](JointSpec& j, const std::string& a) {
                      if (a.size() != 1)
                        throw std::invalid_argument("JointSpec.axis: 'x', 'y' or 'z'");
                      j.axis = a[0];
                    }, "str: the revolute axis, 'x', 'y' or 'z'")
      .def_readwrite("placement", &JointSpec::placement,
                     "(4, 4): the joint's placement in its parent's frame [m]")
      .def_readwrite("mass", &JointSpec::mass, "float: the body's mass [kg]")
      .def_readwrite("lever", &JointSpec::lever, "(3,): the body's centre of mass [m]")
      .def_readwrite("inertia", &JointSpec::inertia,
                     "(3, 3): the body's rotational inertia at its centre [kg m^2]")
      .def_readwrite("name", &JointSpec::name, "str: the joint's name");
  py::class_<EngineSpec> spec(m, "EngineSpec",
                              "The engine's description of a closed loop, by name "
                              "(FastLoop(spec)). n: arms, nv: joints, k: task_dim.");
  spec.def(py::init<>())
      FIELD(joints, "list of JointSpec (nv): the model's joints, each after its parent")
      FIELD(gravity, "(3,): gravity, world frame [m/s^2]")
      FIELD(armature, "(nv,): the rotor inertias [kg m^2]")
      FIELD(ee_parents, "list of int (n): each arm's end frame's parent joint")
      FIELD(ee_placements, "list of (4, 4) (n): each end frame in its parent joint's frame [m]")
      FIELD(v_starts, "list of int (n): each arm's first velocity index")
      FIELD(v_sizes, "list of int (n): each arm's number of velocities")
      FIELD(task_dim, "int: k, the task dimension: 2 (planar) or 3")
      FIELD(spring_arms, "list of int (s): each task spring's arm")
      FIELD(spring_Kp, "list of (k, k) (s): each task spring's stiffness [N/m]")
      FIELD(spring_xd, "list of (k,) (s): each task spring's rest point [m]")
      FIELD(A, "(nv, nv): the linear joint block's stiffness, tau = c - A q - B v [N m/rad]")
      FIELD(B, "(nv, nv): the linear joint block's damping [N m s/rad]")
      FIELD(c, "(nv,): the linear joint block's constant torque [N m]")
      FIELD(D, "(nv, nv): the dissipation matrix, rate v^T D v [N m s/rad]")
      FIELD(gravity_arms, "list of int (n): 1 where the arm's gravity is compensated");
  spec.attr("FIELDS") = py::make_tuple(
      "joints", "gravity", "armature", "ee_parents", "ee_placements", "v_starts", "v_sizes",
      "task_dim", "spring_arms", "spring_Kp", "spring_xd", "A", "B", "c", "D", "gravity_arms");
  m.def("check_spec", &check_spec, py::arg("spec"),
        "Raise ValueError naming the first field of spec missing or of the wrong shape.");
}

#undef FIELD

}  // namespace

PYBIND11_MODULE(_fastloop, m) {
  m.doc() = "coopreach's compiled closed loop (Pinocchio, header-only).";
  // the generated functions' signatures set_generated calls (coopreach/codegen/generated.py)
  m.attr("GENERATED_DYNAMICS_ABI") = 2;
  // run_lanes_adaptive's lane functions (coopreach/codegen/lanes.py): f(arg, res), interleaved
  m.attr("LANES_ABI") = 1;
  bind_results(m);
  bind_spec(m);
  py::class_<FastLoop>(m, "FastLoop")
      .def(py::init<const EngineSpec&>(), py::arg("spec"))
      .def("aba", &FastLoop::aba, py::arg("q"), py::arg("v"), py::arg("tau"),
           "a = ABA(q, v, tau), the rigid-body dynamics alone (the engine's vendored passes)")
      .def("end_jacobian", &FastLoop::end_jacobian, py::arg("i"), py::arg("q"), py::arg("v"),
           "end frame i's 6 x nv LOCAL_WORLD_ALIGNED Jacobian from ABA's first pass at (q, v)")
      .def("acceleration", [](FastLoop& s, const VectorXd& q, const VectorXd& v) {
        return VectorXd(s.acceleration(q, v));
      })
      .def("torques", [](FastLoop& s, const VectorXd& q, const VectorXd& v) {
        return VectorXd(s.torques(q, v));
      })
      .def("rate", &FastLoop::rate)
      .def("set_generated", &FastLoop::set_generated)  // generated.cpp (coopreach/codegen)
      .def("clear_generated", &FastLoop::clear_generated)
      .def("generated", &FastLoop::generated)
      .def("generated_address", &FastLoop::generated_address)  // lanes.cpp: one model's
      .def("rhs", [](FastLoop& s, double t, const VectorXd& y) { return s.rhs(t, y); })
      .def("add_delayed", &FastLoop::add_delayed)
      .def("set_coulomb", &FastLoop::set_coulomb)
      .def("set_barrier", &FastLoop::set_barrier)
      .def("set_spring_saturation", &FastLoop::set_spring_saturation)
      .def("add_energy", &FastLoop::add_energy, py::arg("fn"), py::arg("sz_arg"),
           py::arg("sz_res"), py::arg("sz_iw"), py::arg("sz_w"), py::arg("uses_x"))
      .def("add_image", [](FastLoop& s, int side, int kind, int k, const std::vector<double>& sc,
                           const std::vector<Eigen::Vector2d>& c,
                           const std::vector<Eigen::Vector2d>& size,
                           const std::vector<Eigen::Matrix3d>& R,
                           const std::vector<Eigen::Vector3d>& t, const std::vector<double>& bsc,
                           const std::vector<Eigen::Vector2d>& bc,
                           const std::vector<Eigen::Matrix3d>& bR,
                           const std::vector<Eigen::Vector3d>& bt, double height,
                           double depth_scale, const MatrixXd& Ks, const VectorXd& s_d) {
        ImageBlock b;
        b.side = side; b.kind = kind; b.k = k; b.m = static_cast<int>(s_d.size());
        b.height = height; b.depth_scale = depth_scale; b.Ks = Ks; b.s_d = s_d;
        for (size_t i = 0; i < sc.size(); ++i) {
          PinholeCam cam{sc[i], c[i], size[i], R[i], t[i]};
          PinholeCam bel{bsc[i], bc[i], size[i], bR[i], bt[i]};
          b.cams.push_back(cam);
          b.believed.push_back(bel);
        }
        s.add_image(b);
      })
      .def("floor_us", [](FastLoop& s, const VectorXd& q, const VectorXd& v,
                          const VectorXd& tau, long n) {
        py::gil_scoped_release release;
        return s.floor_us(q, v, tau, n);
      })
      .def("image_force", [](FastLoop& s, int i, const VectorXd& x) {
        return VectorXd(s.images().at(i).force(x));
      })
      .def("start_history", &FastLoop::start_history)
      .def("add_wave", [](FastLoop& s, const VectorXd& b, const VectorXd& S, double T0l,
                          const VectorXd& al, const VectorXd& wl, const VectorXd& phil,
                          double T0r, const VectorXd& ar, const VectorXd& wr,
                          const VectorXd& phir, const VectorXd& nodes,
                          const VectorXd& weights) {
        s.add_wave(b, S, Profile{T0l, al, wl, phil}, Profile{T0r, ar, wr, phir}, nodes,
                   weights);
      })
      .def("wave_audit", [](FastLoop& s, double t, const VectorXd& v) {
        VectorXd out(2 * s.n_waves());
        s.wave_audit(t, v, out.data());
        return out;
      })
      .def("record", [](FastLoop& s, double t, const VectorXd& q, const VectorXd& v,
                        const VectorXd& a) { s.record(t, q, v, a); })
      .def("torques_at", [](FastLoop& s, double t, const VectorXd& q, const VectorXd& v) {
        return VectorXd(s.torques_at(t, q, v));
      })
      .def("run_fixed_at", [](FastLoop& s, double t0, const VectorXd& q0, const VectorXd& v0,
                              double dt, int every, int n_out, double last_dt, int last_steps,
                              bool rk4, double blowup, const VectorXd& times) {
        return fixed_run(s, t0, q0, v0, dt, every, n_out, last_dt, last_steps, rk4, blowup,
                         true, times);
      }, py::arg("t0"), py::arg("q0"), py::arg("v0"), py::arg("dt"), py::arg("every"),
         py::arg("n_out"), py::arg("last_dt"), py::arg("last_steps"), py::arg("rk4"),
         py::arg("blowup"), py::arg("times") = VectorXd())
      .def("diagnostics", [](FastLoop& s, const RowMatrixXd& Q, const RowMatrixXd& V) {
        Diagnostics d = s.diagnostics(Q, V);
        // moved: numpy takes the buffers (no copy of the (N, .) arrays)
        return py::make_tuple(std::move(d.X), std::move(d.T), std::move(d.K), std::move(d.P),
                              std::move(d.Xdot));
      })
      .def("run_adaptive", [](FastLoop& s, const VectorXd& q0, const VectorXd& v0,
                              const VectorXd& t_out, const std::string& method, double rtol, double atol, double max_step,
                              const VectorXd& breaks, double blowup, long max_evaluations,
                              double max_wall_s, py::object progress) {
        std::function<void(double)> report;
        if (!progress.is_none())
          report = [&progress](double t) {
            py::gil_scoped_acquire acquire;
            progress(t);
          };
        AdaptiveRun r;
        {
          py::gil_scoped_release release;
          r = s.run_adaptive(q0, v0, t_out, method, rtol, atol, max_step, breaks, blowup,
                             max_evaluations, max_wall_s, report, python_signals);
        }
        if (r.status == Status::interrupted) throw py::error_already_set();
        return r;
      })
      .def("run_fixed", [](FastLoop& s, const VectorXd& q0, const VectorXd& v0, double dt,
                           int every, int n_out, double last_dt, int last_steps, bool rk4,
                           double blowup) {
        return fixed_run(s, 0.0, q0, v0, dt, every, n_out, last_dt, last_steps, rk4, blowup,
                         false, VectorXd());
      });
  m.def("run_many", &run_many);
  bind_carry(m);  // the closed chain (carry.hpp)
  m.def("run_many_adaptive", &run_many_adaptive_py);
  m.def("run_lanes_adaptive", &run_lanes_adaptive_py, py::arg("loops"), py::arg("q0s"),
        py::arg("v0s"), py::arg("t_out"), py::arg("method"), py::arg("rtol"), py::arg("atol"),
        py::arg("blowup"), py::arg("max_evaluations"), py::arg("max_wall_s"),
        py::arg("kinematics"), py::arg("gravity"), py::arg("aba"), py::arg("trig"),
        py::arg("width"),
        py::arg("threads"),
        "adaptive runs of one model's loops, their right-hand sides evaluated `width` at a "
        "time by the lane functions at these addresses (0: each lane's own dynamics)");
  m.def("run_lanes_fixed", &run_lanes_fixed_py, py::arg("loops"), py::arg("q0s"),
        py::arg("v0s"), py::arg("dt"), py::arg("every"), py::arg("n_out"), py::arg("last_dt"),
        py::arg("last_steps"), py::arg("rk4"), py::arg("blowup"), py::arg("kinematics"),
        py::arg("gravity"), py::arg("aba"), py::arg("trig"), py::arg("width"),
        py::arg("threads"),
        "fixed-step runs (run_many's) of one model's loops, evaluated `width` at a time");
  py::class_<SampledSettings>(m, "SampledSettings")
      .def(py::init<>())
      .def_readwrite("period", &SampledSettings::period)
      .def_readwrite("inner", &SampledSettings::inner)
      .def_readwrite("per_out", &SampledSettings::per_out)
      .def_readwrite("computation_delay", &SampledSettings::computation_delay)
      .def_readwrite("filter", &SampledSettings::filter)
      .def_readwrite("alpha", &SampledSettings::alpha)
      .def_readwrite("resolution", &SampledSettings::resolution)
      .def_readwrite("effort", &SampledSettings::effort)
      .def_readwrite("blowup", &SampledSettings::blowup)
      .def_readwrite("frames_every", &SampledSettings::frames_every)
      .def_readwrite("latency", &SampledSettings::latency)
      .def_readwrite("predict", &SampledSettings::predict);
  py::class_<SampledRun>(m, "SampledRun")
      .def(py::init<FastLoop*, FastLoop*, const SampledSettings&, const VectorXd&,
                    const VectorXd&>(),
           py::keep_alive<1, 2>(), py::keep_alive<1, 3>())
      .def("advance", [](SampledRun& r, long k0, long k1, long n_samples,
                         const RowMatrixXd& noise, Eigen::Ref<RowMatrixXd> Q,
                         Eigen::Ref<RowMatrixXd> V, Eigen::Ref<RowMatrixXd> DE,
                         Eigen::Ref<RowMatrixXd> Tau, const RowMatrixXd& frame_noise) {
        SampledAdvance out;
        {
          py::gil_scoped_release release;
          out = r.advance(k0, k1, n_samples, noise, Q, V, DE, Tau, frame_noise,
                          python_signals);
        }
        if (out.status == Status::interrupted)  // SIGTERM, SIGINT: Python's error
          throw py::error_already_set();
        return out;
      })
      .def("state", [](const SampledRun& r) { return SampledState(r.state()); });
}

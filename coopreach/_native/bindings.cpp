// coopreach._fastloop: the Python bindings of the compiled closed loop (pybind11, Eigen).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "carry_bindings.hpp"
#include "loop.hpp"

namespace py = pybind11;

namespace {

py::list run_many(std::vector<FastLoop*> loops, const std::vector<VectorXd>& q0s,
                   const std::vector<VectorXd>& v0s, double dt, int every, int n_out,
                   double last_dt, int last_steps, bool rk4, double blowup, int threads) {
  std::vector<FixedRun> runs;
  {
    py::gil_scoped_release release;
    runs = run_many_fixed(loops, q0s, v0s, dt, every, n_out, last_dt, last_steps, rk4, blowup,
                          threads);
  }
  py::list out;
  for (auto& r : runs) out.append(py::make_tuple(r.filled, r.Q, r.V, r.D));
  return out;
}

// Polled by the long runs with the GIL released: SIGTERM, SIGINT and the other signals'
// Python handlers run here (in the main thread; elsewhere this is false); a handler that
// raises leaves its exception set, the run stops and the binding raises it.
bool python_signals() {
  py::gil_scoped_acquire acquire;
  return PyErr_CheckSignals() != 0;
}

py::dict adaptive_dict(const AdaptiveRun& r) {
  py::dict out;
  out["filled"] = r.filled;
  out["status"] = r.status;
  out["t_bad"] = r.t_bad;
  out["t_reached"] = r.t_reached;
  out["evaluations"] = r.evaluations;
  out["steps"] = r.steps;
  out["rejected"] = r.rejected;
  out["projected"] = r.projected;
  out["h_mean"] = r.h_mean;
  out["Q"] = r.Q;
  out["V"] = r.V;
  out["D"] = r.D;
  out["tau"] = r.Tau;
  return out;
}

py::list run_many_adaptive_py(std::vector<FastLoop*> loops, const std::vector<VectorXd>& q0s,
                              const std::vector<VectorXd>& v0s, const VectorXd& t_out,
                              const std::string& method, double rtol, double atol,
                              double blowup, const std::vector<long>& max_evaluations,
                              const std::vector<double>& max_wall_s, int threads) {
  std::vector<AdaptiveRun> runs;
  {
    py::gil_scoped_release release;
    runs = run_many_adaptive(loops, q0s, v0s, t_out, method, rtol, atol, blowup,
                             max_evaluations, max_wall_s, threads);
  }
  py::list out;
  for (const auto& r : runs) out.append(adaptive_dict(r));
  return out;
}

}  // namespace

PYBIND11_MODULE(_fastloop, m) {
  m.doc() = "coopreach's compiled closed loop (Pinocchio, header-only).";
  // the generated functions' signatures set_generated calls (coopreach/codegen/generated.py)
  m.attr("GENERATED_DYNAMICS_ABI") = 2;
  py::class_<JointSpec>(m, "JointSpec")
      .def(py::init([](int parent, const std::string& axis, const Eigen::Matrix4d& placement,
                       double mass, const Eigen::Vector3d& lever, const Eigen::Matrix3d& inertia,
                       const std::string& name) {
        return JointSpec{parent, axis.at(0), placement, mass, lever, inertia, name};
      }));
  py::class_<FastLoop>(m, "FastLoop")
      .def(py::init<const std::vector<JointSpec>&, const Eigen::Vector3d&, const VectorXd&,
                    const std::vector<int>&, const std::vector<Eigen::Matrix4d>&,
                    const std::vector<int>&, const std::vector<int>&, int,
                    const std::vector<int>&, const std::vector<MatrixXd>&,
                    const std::vector<VectorXd>&, const MatrixXd&, const MatrixXd&,
                    const VectorXd&, const MatrixXd&, const std::vector<int>&>())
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
        RowMatrixXd Q = RowMatrixXd::Constant(n_out, s.nv(), NAN), V = Q, T = Q, W;
        VectorXd D = VectorXd::Zero(n_out);
        int filled;
        {
          py::gil_scoped_release release;
          filled = s.run_fixed(q0, v0, dt, every, n_out, last_dt, last_steps, rk4, blowup, Q, V,
                               D, t0, &T, &W, times.size() ? &times : nullptr);
        }
        return py::make_tuple(filled, Q, V, D, T, W);  // W: each wave's storage, supply
      }, py::arg("t0"), py::arg("q0"), py::arg("v0"), py::arg("dt"), py::arg("every"),
         py::arg("n_out"), py::arg("last_dt"), py::arg("last_steps"), py::arg("rk4"),
         py::arg("blowup"), py::arg("times") = VectorXd())
      .def("diagnostics", [](FastLoop& s, const RowMatrixXd& Q, const RowMatrixXd& V) {
        Diagnostics d = s.diagnostics(Q, V);
        return py::make_tuple(d.X, d.T, d.K, d.P, d.Xdot);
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
        if (r.status == 4) throw py::error_already_set();
        return adaptive_dict(r);
      })
      .def("run_fixed", [](FastLoop& s, const VectorXd& q0, const VectorXd& v0, double dt,
                           int every, int n_out, double last_dt, int last_steps, bool rk4,
                           double blowup) {
        RowMatrixXd Q = RowMatrixXd::Constant(n_out, s.nv(), NAN), V = Q;
        VectorXd D = VectorXd::Zero(n_out);
        int filled;
        {
          py::gil_scoped_release release;
          filled = s.run_fixed(q0, v0, dt, every, n_out, last_dt, last_steps, rk4, blowup, Q, V, D);
        }
        return py::make_tuple(filled, Q, V, D);
      });
  m.def("run_many", &run_many);
  bind_carry(m);  // the closed chain (carry.hpp)
  m.def("run_many_adaptive", &run_many_adaptive_py);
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
        long bad;
        {
          py::gil_scoped_release release;
          bad = r.advance(k0, k1, n_samples, noise, Q, V, DE, Tau, frame_noise,
                          python_signals);
        }
        if (bad == -2) throw py::error_already_set();  // SIGTERM, SIGINT: Python's error
        return bad;
      })
      .def("state", [](const SampledRun& r) {
        const SampledState& s = r.state();
        py::dict out;
        out["q"] = s.q;
        out["v"] = s.v;
        out["held"] = s.held;
        out["pending"] = s.pending;
        out["v_estimate"] = s.v_est;
        out["q_prev"] = s.q_prev;
        out["has_prev"] = s.has_prev;
        out["dissipated"] = s.dissipated;
        out["injected"] = s.injected;
        out["steps"] = s.steps;
        out["clipped_samples"] = s.clipped_samples;
        out["clipped"] = s.clipped;
        out["frames"] = s.n_frames;
        out["invisible_at"] = s.invisible_at;
        return out;
      });
}

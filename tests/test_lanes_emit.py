"""The lane versions of the generated dynamics are CasADi's compiled functions, bit for bit.

``coopreach.codegen.lanes.emit`` writes each SX instruction as one C statement, in CasADi's
order, over ``double`` (the scalar version) or a vector of 4 doubles (the lane version),
compiled without fused multiply-adds: each lane does the IEEE operations of CasADi's own C,
so every output equals CasADi's exactly (compared with ``==``).
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.codegen import lanes
from coopreach.codegen.generated import generated_dynamics
from coopreach.sym import codegen

if codegen.compiler() is None:
    pytest.skip("no C compiler", allow_module_level=True)

casadi = pytest.importorskip("casadi")


def _dynamics(name: str):
    system = scenarios.get(name).system
    gen = generated_dynamics(system.model, [int(f) for f in system.ee_frame_ids],
                             [(sl.start, sl.stop - sl.start) for sl in system.v_slices])
    assert gen is not None and gen.functions is not None
    lib = lanes.lane_dynamics(gen.functions, system.nv)
    assert lib is not None
    return gen, lib, system.nv


def _interleave(rows: list[np.ndarray]) -> np.ndarray:
    """Lane l's vector at [e * L + l]."""
    return np.stack(rows, axis=1).ravel()


@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_lane_and_scalar_functions_equal_casadis_compiled_c(name: str) -> None:
    gen, lib, nv = _dynamics(name)
    rng = np.random.default_rng(7)
    L = lib.width
    for name_f in lanes.NAMES:
        f = gen.functions[name_f]
        direct = gen.evaluator.direct[name_f]
        n_out = [f.numel_out(i) for i in range(f.n_out())]
        lane_inputs: list[list[np.ndarray]] = [[] for _ in range(f.n_in())]
        expected = []
        for _ in range(L):
            q = rng.uniform(-3.0, 3.0, nv)
            by_name = {"q": q, "v": rng.normal(0, 2.0, nv), "tau": rng.normal(0, 20.0, nv),
                       "cs": np.concatenate([np.cos(q), np.sin(q)])}
            ins = [by_name[f.name_in(i)] for i in range(f.n_in())]
            for i, x in enumerate(ins):
                lane_inputs[i].append(x)
            expected.append([o.copy() for o in direct(*ins)])
            scalar = lib.call(name_f, ins, n_out, lanes=False)
            for s, e in zip(scalar, expected[-1], strict=True):
                np.testing.assert_array_equal(s, e)
        out = lib.call(name_f, [_interleave(x) for x in lane_inputs], n_out)
        for o, size in zip(out, n_out, strict=True):
            assert o.shape == (size * L,)
        for lane in range(L):
            for k, o in enumerate(out):
                np.testing.assert_array_equal(o.reshape(-1, L)[:, lane], expected[lane][k],
                                              err_msg=f"{name_f} output {k} lane {lane}")


def test_every_operation_the_emitter_writes_is_the_scalar_one_in_each_lane(tmp_path,
                                                                           monkeypatch):
    """Arithmetic and the C library's functions, lane by lane, against NumPy's doubles."""
    x, y = casadi.SX.sym("x"), casadi.SX.sym("y")
    exprs = [x + y, x - y, x * y, x / y, -x, x ** 2, 2 * x, 1 / x, casadi.sqrt(y),
             casadi.sin(x), casadi.cos(x), casadi.exp(x), casadi.log(y), casadi.fabs(x),
             casadi.tanh(x), casadi.atan2(x, y), casadi.fmin(x, y), casadi.fmax(x, y),
             casadi.power(y, 2.5), casadi.power(y, x)]
    f = casadi.Function("f", [x, y], [casadi.vertcat(*exprs)])
    functions = {n: f for n in lanes.NAMES}  # the library's three names, one function
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    lib = lanes.lane_dynamics(functions, 1)
    assert lib is not None
    xs, ys = np.array([0.3, -1.7, 2.5, 1e-3]), np.array([1.1, 0.4, 3.0, 7.5])
    out = lib.call("aba", [xs, ys], [len(exprs)])[0].reshape(len(exprs), 4)
    for lane in range(4):
        one = lib.call("aba", [xs[lane:lane + 1], ys[lane:lane + 1]], [len(exprs)],
                       lanes=False)[0]
        np.testing.assert_array_equal(out[:, lane], one)
        want = np.array(f(xs[lane], ys[lane])).ravel()  # CasADi's virtual machine
        # the VM's libm calls are the C library's too; arithmetic is IEEE: equal
        np.testing.assert_array_equal(one, want)


def test_an_operation_without_c_is_refused() -> None:
    x = casadi.SX.sym("x")
    f = casadi.Function("f", [x], [casadi.if_else(x > 0, x, -x)])
    with pytest.raises(lanes.LanesUnsupported, match="operation"):
        lanes.emit(f, "f", 4)
    s = casadi.SX.sym("s", casadi.Sparsity.diag(2))
    g = casadi.Function("g", [s], [2 * s.nz[0]])
    with pytest.raises(lanes.LanesUnsupported, match="sparse"):
        lanes.emit(g, "g", 4)

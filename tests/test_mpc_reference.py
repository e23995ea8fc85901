"""The expert's MPC QP (eq. 10–12) against an outside formulation and solver: the same problem
written directly in cvxpy (states as variables, the cone and the box per step) and solved by
Clarabel through cvxpy, on MPC problems recorded in closed loop (both variants on the paper
scenario, the adaptive one on `random` and `hard`). The fast backend must reach the optimum (its objective no worse than
cvxpy's beyond round-off) and satisfy eq. 12 exactly; the Clarabel backend must agree with
cvxpy to interior-point tolerance."""

import numpy as np
import pytest
from _support import require

cp = require("cvxpy")

from swarm_env import _core  # noqa: E402
from swarm_env.bench import cvxpy_mpc_problem, mpc_objective  # noqa: E402
from swarm_env.config import make_config  # noqa: E402
from swarm_env.expert import expert_config  # noqa: E402


@pytest.mark.parametrize(
    ("scenario", "policy", "seed"),
    [("paper", "pso-mpc", 0), ("paper", "pso-mpc-paper", 0), ("random", "pso-mpc", 3), ("hard", "pso-mpc", 5)],
)
def test_fast_and_clarabel_backends_solve_the_cvxpy_formulation(scenario, policy, seed):
    rec = _core.record_mpc_problems(make_config(scenario).to_json(), expert_config(policy).to_json(), [seed])
    p = rec["params"]
    prob, x0, x_ref, u = cvxpy_mpc_problem(p)
    n = len(rec["x0"])
    # Every 7th problem (≈ 250 per episode), including the active-limit ones of the avoidance.
    picked = range(0, n, 7)
    active = 0
    for i in picked:
        x0.value, x_ref.value = rec["x0"][i], rec["x_ref"][i]
        prob.solve(solver=cp.CLARABEL)
        assert prob.status == cp.OPTIMAL, (i, prob.status)
        ref = np.asarray(u.value)
        j_ref = mpc_objective(p, rec["x0"][i], rec["x_ref"][i], ref)
        fast, clar = rec["u_fast"][i], rec["u_clarabel"][i]
        j_fast = mpc_objective(p, rec["x0"][i], rec["x_ref"][i], fast)
        j_clar = mpc_objective(p, rec["x0"][i], rec["x_ref"][i], clar)
        scale = max(abs(j_ref), 1.0)
        # The fast backend is exact: no worse than cvxpy's interior point beyond round-off, and
        # within its tolerance of it.
        assert j_fast <= j_ref + 1e-9 * scale, (i, j_fast, j_ref)
        assert j_fast == pytest.approx(j_ref, rel=1e-6, abs=1e-9)
        assert j_clar == pytest.approx(j_ref, rel=1e-6, abs=1e-9)
        # eq. 12 holds exactly for the fast backend.
        assert np.all(np.hypot(fast[:, 0], fast[:, 1]) <= p["max_acc"] + 1e-9)
        assert np.all(np.abs(fast[:, 2]) <= p["max_acc_z"] + 1e-9)
        # Inputs: equal up to the interior point's distance from active limits.
        np.testing.assert_allclose(fast, ref, atol=5e-3)
        active += bool(
            np.any(np.hypot(fast[:, 0], fast[:, 1]) > p["max_acc"] - 1e-6)
            or np.any(np.abs(fast[:, 2]) > p["max_acc_z"] - 1e-6)
        )
    assert len(picked) > 100
    if scenario == "paper":
        assert active > 0, "the paper scenario's avoidance must reach a limit in some problem"


def test_record_mpc_problems_rejects_bad_input():
    sc, ex = make_config("paper").to_json(), expert_config("pso-mpc").to_json()
    with pytest.raises(ValueError, match="seeds"):
        _core.record_mpc_problems(sc, ex, [])
    with pytest.raises(ValueError, match="expert"):
        _core.record_mpc_problems(sc, '{"mpc_solver": "osqp"}', [0])

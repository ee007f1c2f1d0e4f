"""Regenerate tests/data/controller_golden.npz: every built-in coordinator in a closed loop.

Each case builds a coordinator the way a run does (``bench.coordinators.make_coordinator`` and
``run_info`` of a built-in scenario with overrides) and couples it for ``--steps`` control
steps to :class:`SyntheticRig`, a plant in plain numpy that needs nothing of the bench's NS or
PS code: a linear NS box on ``n_links`` linear-elastic links, G = k J, and a table that
realises its command a fixed number of steps late. The file keeps, per case, the SHA-256 of
the (steps, 6) table commands and (steps, n_links) NS forces (bit-for-bit identity) and
every ``DECIMATE``-th row (to see where a mismatch starts), plus the numpy and numba versions
it was made with.

Record and compare with ``--fresh-cache`` (numba compiles everything in this process, in
the order of the cases): the machine code numba makes for a kernel depends on what the
compiling process had compiled before (a callee compiled in the same process can be inlined
into its caller, one loaded from the on-disk cache is not, and under the kernels' fast-math
flags the two round differently in the last bits), so only the same compile history gives
the same bits. tests/test_link_count.py compares the current coordinators against the file,
bit for bit in a fresh-cache child and to a tolerance in its own process: the file was made
at commit 90c8dd5, before the coordinators took the link count from the shapes of their
inputs, so it proves that the 4-link path kept its bits. Regenerate only when a change of a
coordinator's numbers is intended, and say why in the commit.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

#: Bounds that the commands of the synthetic rig reach (its table moves about 2 cm, its
#: forces about 1890 N).
BOUNDS_ACTIVE = ["controller.bound_displacement=0.01", "controller.bound_force=1880"]
#: Cases: name -> (built-in scenario, overrides). The coordinators of the default run
#: (``mujoco``: the closed form), ``mujoco-adaptive`` and ``ideal`` (DAQP, N = 5), the other
#: backends and horizons, and every baseline.
CASES = {
    "closed_form": ("mujoco", []),
    "closed_form_N4": ("ideal", ["controller.backend=closed_form", "controller.horizon=4"]),
    "daqp_N5": ("ideal", []),
    "daqp_N5_bounds_active": ("ideal", BOUNDS_ACTIVE),
    "osqp_N2": ("ideal", ["controller.backend=osqp", "controller.horizon=2"]),
    "osqp_N2_bounds_active": ("ideal", ["controller.backend=osqp", "controller.horizon=2"]
                              + BOUNDS_ACTIVE),
    "adaptive": ("mujoco-adaptive", []),
    "adaptive_daqp_N3": ("mujoco-adaptive", ["controller.adaptive_horizon=3",
                                             "controller.backend=daqp",
                                             "controller.weight_increment=1e-3"]),
    "naive": ("ideal", ["controller.kind=naive"]),
    "horiuchi": ("ideal", ["controller.kind=horiuchi"]),
    "model_based": ("ideal", ["controller.kind=model_based"]),
    "tracking_mpc": ("ideal", ["controller.kind=tracking_mpc"]),
    "tracking_mpc_closed_form": ("ideal", ["controller.kind=tracking_mpc",
                                           "controller.backend=closed_form"]),
}
#: Rows kept in full (every DECIMATE-th step).
DECIMATE = 16
DEFAULT_STEPS = 400
#: The table's lag behind its command in the synthetic rig, control steps (assumed: short
#: against the paper's 92, so that the predictors' horizons reach past it in 400 steps).
RIG_DELAY = 24
#: What every case's coordinator is told of the rig: the table's delay, as the delay model of
#: the regulation MPC (one prediction step of the delay) and the baselines' per-DOF delays.
RIG_MODEL = ["controller.delay_steps=" + str([RIG_DELAY] * 6), "controller.ts_model=delay",
             f"controller.prediction_steps={RIG_DELAY}"]
OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "controller_golden.npz"


class SyntheticRig:
    """A linear stand-in for the rig with ``n_links`` links, from a seeded draw.

    NS: M qdd + f + J^T lam = 0 with f = K0 q + C0 qd + J^T t0 (M (6, 6) SPD around the
    550 kg box, J (n, 6), pretension t0 (n,) near 1742 N, K0, C0 (6, 6)), so that lam_NS = -t0
    holds it at rest at q = 0; NSTerms (M, f, J, K_ns = K0, C_ns = C0). PS: links of
    stiffness k, lam_PS = t0 - G q_PS with G = k J (the predictive gain, exact here), the table
    pose q_PS(k) = u_PS(k - ``delay``). The NS starts displaced by ``q0`` and integrates with
    semi-implicit Euler at ``dt`` under lam_NS = u_NS of the previous step (eq. (32)).
    """

    def __init__(self, n_links: int, dt: float, delay: int = RIG_DELAY, seed: int = 0,
                 stiffness: float = 1.0e4) -> None:
        rng = np.random.default_rng(seed)
        a = rng.normal(size=(6, 6))
        self.M = np.diag([550.0, 550.0, 550.0, 90.0, 80.0, 100.0]) + 5.0 * (a @ a.T)
        self.J = rng.normal(size=(n_links, 6)) * 0.5
        self.K0 = np.diag([3e3, 3e3, 1e2, 3e2, 3e2, 8e2])
        self.C0 = np.diag([300.0, 300.0, 300.0, 30.0, 30.0, 30.0])
        self.t0 = 1742.0 + rng.normal(size=n_links) * 20.0
        self.G = stiffness * self.J
        self.q0 = rng.normal(size=6) * 0.01
        self.dt, self.delay, self.n_links = float(dt), int(delay), int(n_links)

    def terms(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, ...]:
        """(M, f, J, K_ns, C_ns) at the NS state (q, qd)."""
        f = self.K0 @ q + self.C0 @ qd + self.J.T @ self.t0
        return self.M, f, self.J, self.K0, self.C0

    def run(self, coordinator, steps: int, clock=None) -> tuple[np.ndarray, np.ndarray]:
        """Couple ``coordinator`` (reset here, bound by the caller) for ``steps`` steps;
        returns the commands u_PS (steps, 6) and u_NS (steps, n_links) it gave."""
        from controllers.base import NSTerms

        n = self.n_links
        q_ns, qd_ns = self.q0.copy(), np.zeros(6)
        lam_ns = -self.t0.copy()
        sent = np.zeros((self.delay + 1, 6))
        q_ps, qd_ps = np.zeros(6), np.zeros(6)
        out_ps, out_ns = np.zeros((steps, 6)), np.zeros((steps, n))
        coordinator.reset()
        for k in range(steps):
            lam_ps = self.t0 - self.G @ q_ps
            m, f, j, k_ns, c_ns = self.terms(q_ns, qd_ns)
            qdd = np.linalg.solve(m, -(f + j.T @ lam_ns))
            if clock is not None:
                clock.k, clock.t = k, k * self.dt
                clock.qdd_ns[:] = qdd
            u_ps, u_ns = coordinator.step(q_ps.copy(), qd_ps.copy(), lam_ps, q_ns.copy(),
                                          qd_ns.copy(), lam_ns.copy(),
                                          NSTerms(m, f, j, k_ns, c_ns), self.G.copy())
            out_ps[k], out_ns[k] = u_ps, u_ns
            sent[k % (self.delay + 1)] = u_ps
            q_next = sent[(k + 1) % (self.delay + 1)] if k + 1 >= self.delay else np.zeros(6)
            qd_ps = (q_next - q_ps) / self.dt
            q_ps = q_next.copy()
            lam_ns = np.array(u_ns, dtype=float)
            qdd = np.linalg.solve(m, -(f + j.T @ lam_ns))
            qd_ns = qd_ns + self.dt * qdd
            q_ns = q_ns + self.dt * qd_ns
        return out_ps, out_ns


def record(case: str, steps: int) -> dict[str, np.ndarray]:
    """Run one case: {"u_ps": (steps, 6), "u_ns": (steps, n_links)}. BLAS runs on one thread,
    as in ``rtht run`` (a pool may split numpy's products differently from call to call)."""
    from bench import coordinators
    from bench.config import DT
    from bench.loop import realtime
    from bench.scenarios import load

    realtime.limit_blas_threads(1)
    name, overrides = CASES[case]
    scenario = load(name, overrides + RIG_MODEL)
    coordinator = coordinators.as_coordinator(coordinators.make_coordinator(scenario))
    info = coordinators.run_info(scenario)
    coordinator.bind(info)
    rig = SyntheticRig(scenario.links.n, DT)
    u_ps, u_ns = rig.run(coordinator, steps, info.clock)
    return {"u_ps": u_ps, "u_ns": u_ns}


def digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="control steps per case")
    parser.add_argument("--smoke", action="store_true", help="20 steps per case, write nothing")
    parser.add_argument("--fresh-cache", action="store_true",
                        help="compile every kernel in this process (an empty numba cache)")
    args = parser.parse_args(argv)
    cache = None
    if args.fresh_cache:                  # before numba is imported (bench and controllers)
        cache = tempfile.mkdtemp(prefix="controller-golden-numba-")
        os.environ["NUMBA_CACHE_DIR"] = cache
    try:
        return _write(args)
    finally:
        if cache is not None:
            shutil.rmtree(cache, ignore_errors=True)


def _write(args) -> int:
    import numba

    steps = 20 if args.smoke else args.steps
    data = {"numpy_version": np.array(np.__version__), "numba_version": np.array(numba.__version__),
            "steps": np.array(steps)}
    for case in CASES:
        for name, a in record(case, steps).items():
            data[f"{case}/{name}/sha256"] = np.array(digest(a))
            data[f"{case}/{name}/rows"] = a[::DECIMATE]
    if args.smoke:
        print(f"recorded {len(CASES)} cases of {steps} steps (not written)")
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data)
    print(f"wrote {args.out} ({len(CASES)} cases of {steps} steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

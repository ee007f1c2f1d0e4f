"""The viscous dampers of the ``mujoco-damper`` scenario: the c that gives the true system's x
and y pendulum modes a stated damping ratio, from the linearization at q = 0.

The true system (the twin) linearized at q = 0 in the table-frame pose q (m, rad) of the box's
top face T::

    M qdd + C qd + K q = 0,
    M = [[m I, -m [r_C]x], [m [r_C]x, I_C + m (|r_C|^2 I - r_C r_C^T)]],  r_C = (0, 0, -h/2)
    C = c_t A^T A + c_r diag(0, 0, 0, 1, 1, 1) + sum_d c_d j_d^T j_d,     A = [I, -[r_C]x]
    K = bench.rig.stiffness_at_rest (the cords linear-elastic, gravity, the yaw spring)

(paper eq. (5): c_t at C, c_r on the angular velocity; j_d = u_d^T [I, -[a_d]x] the rate of
damper d's length, u_d its unit direction, a_d its bench anchor). The damping ratio of a mode
is -Re(lambda) / |lambda| of its eigenvalue of the quadratic problem. The dampers are the
scenario's two pairs, in x and in y, each damper of one pair with the same c; c_x and c_y are
found by bisection so that the x and the y pendulum mode (the modes whose shapes are most x,
most y) each have the target ratio::

    python scripts/damper_design.py                 # target 0.20: prints c_x, c_y and the modes
    python scripts/damper_design.py --target 0.15
    python scripts/damper_design.py --smoke         # the modes without dampers only
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.linalg import eig


def _cross(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def linear_model(scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C, K) (6, 6) of the twin of ``scenario`` at q = 0 (module docstring); the damper
    links' c from their law fields (viscous, alpha = 1 only)."""
    from bench import rig

    ns, links = scenario.ns, scenario.links
    m, w, b, h = ns.mass, ns.width, ns.depth, ns.height
    r_c = np.array([0.0, 0.0, -h / 2])
    inertia_c = m / 12 * np.diag([b * b + h * h, w * w + h * h, w * w + b * b])
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    M[:3, 3:] = -m * _cross(r_c)
    M[3:, :3] = m * _cross(r_c)
    M[3:, 3:] = inertia_c + m * (r_c @ r_c * np.eye(3) - np.outer(r_c, r_c))
    A = np.hstack([np.eye(3), -_cross(r_c)])
    C = ns.damping_translational * A.T @ A
    C[3:, 3:] += ns.damping_rotational * np.eye(3)
    for i in links.dampers:
        fields = links.law_fields[i]
        if links.laws[i] != "viscous" or fields.get("alpha", 1.0) != 1.0:
            raise ValueError(f"link {links.names[i]!r}: only linear viscous dampers here")
        u = links.fixed[i] - links.anchors[i]
        u /= np.linalg.norm(u)
        j = u @ np.hstack([np.eye(3), -_cross(links.anchors[i])])
        C += fields["damping"] * np.outer(j, j)
    K = rig.stiffness_at_rest(links, ns)
    return M, C, K


def modes(M, C, K) -> list[tuple[float, float, np.ndarray]]:
    """(frequency Hz, damping ratio, |shape| (6,)) of each underdamped mode, slowest first."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    state = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    values, vectors = eig(state)
    out = []
    for lam, vec in zip(values, vectors.T):
        if lam.imag > 1e-9:
            shape = np.abs(vec[:n])
            out.append((abs(lam) / (2 * np.pi), -lam.real / abs(lam), shape / shape.max()))
    return sorted(out, key=lambda mode: mode[0])


def pendulum_ratio(scenario, dof: int) -> tuple[float, float]:
    """(frequency Hz, damping ratio) of the mode whose shape is most along ``dof`` (0: x)."""
    M, C, K = linear_model(scenario)
    best = max(modes(M, C, K), key=lambda mode: mode[2][dof] / mode[2].sum())
    return best[0], best[1]


def with_dampers(c_x: float, c_y: float):
    """The ``mujoco-damper`` scenario with dampers of c_x (the x pair) and c_y (the y pair)."""
    from bench import scenarios

    base = scenarios.load("mujoco-damper")
    links = []
    for link in scenarios.BUILTIN["mujoco-damper"][1]["specimen"]["links"]:
        link = dict(link)
        if link.get("law") == "viscous":
            link["damping"] = c_x if abs(link["anchor"][0]) > 0 else c_y
        links.append(link)
    return scenarios.replace(base, {"specimen": {"links": tuple(links)}})


def solve(target: float, dof: int, other: float) -> float:
    """The c of the pair along ``dof`` (0: x, 1: y) that gives that pendulum mode ``target``,
    the other pair's c ``other``; bisection to 1e-6 N s/m."""
    low, high = 0.0, 5000.0
    while high - low > 1e-6:
        mid = 0.5 * (low + high)
        c = (mid, other) if dof == 0 else (other, mid)
        if pendulum_ratio(with_dampers(*c), dof)[1] < target:
            low = mid
        else:
            high = mid
    return 0.5 * (low + high)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--target", type=float, default=0.20,
                        help="damping ratio of the x and y pendulum modes (default 0.20)")
    parser.add_argument("--smoke", action="store_true", help="the modes without dampers only")
    args = parser.parse_args(argv)
    bare = with_dampers(0.0, 0.0)
    for f, zeta, shape in modes(*linear_model(bare)):
        print(f"no dampers: {f:.4f} Hz, zeta {zeta:.4f}, shape {np.round(shape, 3)}")
    if args.smoke:
        return 0
    c_x, c_y = 0.0, 0.0
    for _ in range(20):  # the pairs couple weakly through the modes: iterate to a fixed point
        new_x = solve(args.target, 0, c_y)
        new_y = solve(args.target, 1, new_x)
        done = abs(new_x - c_x) < 1e-4 and abs(new_y - c_y) < 1e-4
        c_x, c_y = new_x, new_y
        if done:
            break
    print(f"c_x = {c_x:.2f} N s/m, c_y = {c_y:.2f} N s/m per damper")
    for dof in (0, 1):
        f, zeta = pendulum_ratio(with_dampers(c_x, c_y), dof)
        print(f"{'xy'[dof]} pendulum mode: {f:.4f} Hz, zeta {zeta:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

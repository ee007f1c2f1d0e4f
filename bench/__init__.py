"""rtht-bench: a virtual bench for real-time hybrid testing of multibody systems.

Where the paper's equations live (Nordtorp, Dertimanis, Abbiati, Chatzi, *Model Predictive
Control for Real-Time Hybrid Testing of Multibody Dynamical Systems*; the coordinator's side
is indexed in :mod:`controllers`):

| paper | what | module |
|---|---|---|
| eqs (1)-(5), App. A (A.1)-(A.4) | the NS box: kinematics, Kane's equations, loads | bench.ns.kane (derivation: the rigid body, the paper's four cords and one generic link), bench.ns.codegen -> bench.ns.generated, bench.ns.model |
| eq. (4) | inertia (the physical box; as printed it swaps w and b) | bench.ns.kane |
| eq. (5) | external load f_x, f_y = amplitudes x Gamma(t) | bench.ns.model (external_load) |
| eqs (6)-(9), (11), (15) | the cords (any layout: the links): lengths, elongations, tensions, pretension f0 | bench.ns.kane (tension, tension_link), bench.ns.model (cord_state, cord_terms), bench.ps.cordlaw (plant laws), bench.ps.model (link_elongations) |
| eq. (8) | f0 = m g l0 / (4 l); for any layout the pretensions that hold the box at q = 0 | bench.rig (Specimen.pretension), bench.config (Scenario.pretension) |
| eqs (12)-(14) | NS interface force, M qdd + f + J^T lam = 0, J (n_links, 6) of any layout | bench.ns.model (acceleration, terms: the paper's generated J or links_jacobian over the link table) |
| eqs (16)-(18) | coupling: x_PS = x_NS, lam_PS + lam_NS = 0 | bench.loop.hybrid, bench.plants.base (signs) |
| eq. (28) | first-order-lag transfer system of the ideal plant | bench.plants.ideal |
| eq. (30) | predictive cord gain G = k J (pseudo-inverse form); diag(k_i) J for any layout | bench.ps.model (equilibrium_gain) |
| eqs (32)-(34) | lam linear over a control step; RK2 of the NS | bench.ns.model (step_rk2) |
| Sec. 3.4 | the time-stepping loop | bench.loop.hybrid, bench.loop.kernels |
| eqs (36)-(38) | error indices J1, J2, J3 (and J3 on lam - lam(0)) | bench.analysis.metrics |
| Sec. 5.1, Table 4 | delay identification; conditioning filter | bench.analysis.identify, bench.ps.filters, bench.ps.sensors |
| Tables 1-3, 5-6 | reproduction of the studies | scripts/reproduce_paper.py, bench.app.sweeps (paper-table3) |
"""

from controllers.numba_cache import use_versioned_cache

use_versioned_cache()  # numba's cache keyed by the sources, before any bench kernel is defined

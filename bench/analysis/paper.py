"""The paper's published indices, in one place, for the tables that put the bench beside it.

Every value is copied from the paper's tables (the source is on each constant). J1 in control
steps, J2 and J3 in percent, eqs (36)-(38); columns x, y, z, roll, pitch, yaw, overall (J1,
J2) and load cells 1-4, overall (J3).

What the paper's J3 measures, and which of the bench's indices stands beside it: eq. (38)
normalises the force residual lam_PS + lam_NS by the RMS of the force. The bench's ``J3`` is
that on the total force, whose RMS is dominated by the 1742 N pretension; its ``J3_dynamic``
is the same on lam - lam(0), the force the motion adds. The paper reports, for its lab test,
J3 = 11.26 % together with "a deviation of only a few Newton" in the force sum (Sec. 5.3),
which only fits a normalisation by the dynamic force: tables therefore put ``J3_dynamic``
beside the paper's J3 and give ``J3`` on the total force apart.
"""

from __future__ import annotations

# Source: paper Table 1 (J2 of the vRTHT, %) and Table 2 (J3, %); J1 = 0 in every DOF.
TABLE_1_J1 = (0, 0, 0, 0, 0, 0, 0)
TABLE_1_J2 = (0.024, 0.018, 0.057, 0.012, 0.014, 0.004, 0.017)
TABLE_2_J3 = (0.009, 0.013, 0.008, 0.013, 0.011)
# Source: paper Table 3 (J1 steps, J2 overall %, J3 overall %) for baseline, k/2, 2k, tau/2,
# 2 tau.
TABLE_3 = {"baseline": (0, 0.017, 0.011), "k_half": (0, 0.319, 0.020),
           "k_double": (0, 0.207, 0.006), "tau_half": (1, 2.321, 0.018),
           "tau_double": (0, 1.353, 0.010)}
# Source: paper Table 4 (identified lag, control steps, per DOF) and its average.
TABLE_4 = (103, 97, 92, 84, 89, 90, 92.5)
# Source: paper Table 5 (J1, J2 of the RTHT) and Table 6 (J3).
TABLE_5_J1 = (10, 4, 3, -9, -4, -1, 9)
TABLE_5_J2 = (1.47, 1.11, 2.55, 1.28, 0.76, 5.48, 1.42)
TABLE_6_J3 = (8.72, 10.94, 5.88, 13.99, 11.26)

"""The time-stepping loop of a hybrid test (paper Sec. 3.4).

``hybrid`` runs it (plant, coordinator, NS), ``kernels`` holds its compiled per-step
bookkeeping, ``interlocks`` its safety guard and safe stop, ``energy`` the spurious-energy
monitor and ``realtime`` the wall-clock pacer. Imports :mod:`bench.plants`,
:mod:`bench.coordinators` and the layers below them.
"""

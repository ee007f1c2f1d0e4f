"""The physical substructure's parts and the predictive models of the physical side.

``cordlaw`` (the cords' tension laws of the plants), ``sensors`` and ``filters`` (the load
cells' and the pose's measurement chains, Sec. 5.1), ``faults`` (injected sensor faults),
``model`` (the coordinator's predictive cord model, eq. (30)) and ``ts_model`` (an identified
transfer-system model). Imports the leaf layer and :mod:`bench.ns.model`.
"""

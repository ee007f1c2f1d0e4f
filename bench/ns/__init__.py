"""The numerical substructure (NS): the 6-DOF box of paper eqs (1)-(5), App. A.

``kane`` derives it with Kane's method in SymPy, ``codegen`` writes ``generated`` (the
compiled mass matrix, forcing and cord Jacobian), ``model`` integrates it at the control
step (eqs (12)-(14), (32)-(34)), ``reference`` simulates the monolithic reference systems and
``loads`` is its external load (eq. (5) and the other load cases). Imports only the leaf
layer (``bench.config``, ``bench.errors``, ``bench.load_files``).
"""

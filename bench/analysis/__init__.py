"""What a run's series mean: ``metrics`` (the paper's J1-J3, eqs (36)-(38), and the reference
error), ``identify`` (delay identification, Sec. 5.1, Table 4), ``results`` (the run folder's
files) and ``paper`` (the paper's table values to compare against). Imports the layers below
(plants and loop), never :mod:`bench.app`.
"""

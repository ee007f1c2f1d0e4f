"""What users run: ``cli`` (the ``rtht`` command), ``runner`` (a whole scored run),
``sweeps``, ``benchmarks``, ``plots``, ``render`` and ``viewer`` (videos and the interactive
view), ``outdir`` (locked, staged output folders), ``workers`` and ``signals``. The top layer:
nothing below imports it.
"""

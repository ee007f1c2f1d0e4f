"""``python -m bench``: the ``rtht`` command (bench/app/cli.py)."""

from bench.app.cli import main

raise SystemExit(main())

"""``python -m bench``: the ``rtht`` command (bench/app/cli.py)."""

import sys

try:
    from bench.app.cli import main
except KeyboardInterrupt:  # a Ctrl-C before the command's own handler is installed
    print("rtht: interrupted; nothing was written", file=sys.stderr)
    raise SystemExit(1) from None

raise SystemExit(main())

"""``python -m ddmpc.adapters.cli``: the ``ddmpc`` command."""

from ddmpc.adapters.cli import main

raise SystemExit(main())

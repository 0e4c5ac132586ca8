from ddmpc.adapters.cli import main

raise SystemExit(main())

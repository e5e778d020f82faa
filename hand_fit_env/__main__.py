"""``python -m hand_fit_env``: the ``hand-fit`` command."""

from hand_fit_env.cli import main

raise SystemExit(main())

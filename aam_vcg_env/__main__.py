"""``python -m aam_vcg_env`` is the ``aam-vcg`` command."""

from aam_vcg_env.cli import main

raise SystemExit(main())

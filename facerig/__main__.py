"""``python -m facerig``: the same as the ``facerig`` command."""

from .cli import main

raise SystemExit(main())

"""``python -m graspjax`` is the ``graspjax`` command."""
import sys

from graspjax.cli import main

sys.exit(main())

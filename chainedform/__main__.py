"""``python -m chainedform``: the same as the ``chainedform`` command."""

import sys

from chainedform.cli import main

sys.exit(main())

"""``python -m mpc_koopman.cli``: the same as the ``mpc-koopman`` console script."""

import sys

from . import main

sys.exit(main())

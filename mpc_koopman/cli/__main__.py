"""``python -m mpc_koopman.cli``: the same as the ``mpc-koopman`` console script."""

import sys

from mpc_koopman.cli import main

sys.exit(main())

"""``python -m jaxmpc``: the command line, as the ``jaxmpc`` script (:mod:`jaxmpc.cli`)."""

import sys

from jaxmpc.cli import main

sys.exit(main())

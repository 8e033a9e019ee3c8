"""``python -m jaxmpc``: the command line, as the ``jaxmpc`` script ([`jaxmpc.cli`][jaxmpc.cli])."""

import sys

from jaxmpc.cli import main

sys.exit(main())

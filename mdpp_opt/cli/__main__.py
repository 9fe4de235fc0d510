"""``python -m mdpp_opt.cli``: the ``mdpp`` command."""

import sys

from mdpp_opt.cli.main import main

sys.exit(main())

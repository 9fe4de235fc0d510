"""``python -m mdpp_opt`` works like ``mdpp``."""

import sys

from mdpp_opt.cli import main

sys.exit(main())

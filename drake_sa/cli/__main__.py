"""``python -m drake_sa.cli``: the same as the ``drake-sa`` command."""

import sys

from drake_sa.cli import main

sys.exit(main())

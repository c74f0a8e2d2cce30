"""``python -m mindseye``: the same as the ``mindseye`` command."""

import sys

from mindseye.cli import main

sys.exit(main())

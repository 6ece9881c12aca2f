"""``python -m mssr_drake.cli``: the ``mssr`` command."""

import sys

from mssr_drake.cli import main

if __name__ == "__main__":          # (not when a walk over the package imports it)
    sys.exit(main())

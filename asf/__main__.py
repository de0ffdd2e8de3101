"""``python -m asf``: the ``asf`` command line (the same as the console script)."""

import sys

from asf.cli import main

if __name__ == "__main__":
    sys.exit(main())

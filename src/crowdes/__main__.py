"""``python -m crowdes``: the ``crowdes`` command line."""

import sys

from crowdes.cli import main

if __name__ == "__main__":
    sys.exit(main())

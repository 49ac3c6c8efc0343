"""``python -m afcontrol``: the same as the ``afcontrol`` command."""

import sys

from afcontrol.cli.main import main

if __name__ == "__main__":
    sys.exit(main())

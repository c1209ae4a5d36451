"""``python -m skelevo.cli`` is the ``skelevo`` command."""

import sys

from skelevo.cli import main

sys.exit(main())

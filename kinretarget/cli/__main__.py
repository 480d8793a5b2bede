"""``python -m kinretarget.cli``: the ``kinretarget`` command."""

import sys

from kinretarget.cli.command import main

sys.exit(main())

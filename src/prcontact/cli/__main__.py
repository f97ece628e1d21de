"""``python -m prcontact.cli``, as ``prcontact``."""

import sys

from prcontact.cli import main

sys.exit(main())

import sys

from prcontact.cli import main

sys.exit(main())

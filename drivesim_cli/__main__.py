import sys

from drivesim_cli import main

sys.exit(main())

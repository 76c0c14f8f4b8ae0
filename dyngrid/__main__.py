import sys

from dyngrid.cli.main import main

sys.exit(main())

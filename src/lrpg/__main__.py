import sys

from lrpg.cli import main

sys.exit(main())

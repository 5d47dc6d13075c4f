import sys

from mjnav.cli import main

sys.exit(main())

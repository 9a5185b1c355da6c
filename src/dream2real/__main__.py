import sys

from dream2real.cli import main

sys.exit(main())

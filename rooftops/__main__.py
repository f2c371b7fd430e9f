import sys

from rooftops.cli import main

sys.exit(main())

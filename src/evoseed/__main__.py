import sys

from evoseed.cli import main

sys.exit(main())

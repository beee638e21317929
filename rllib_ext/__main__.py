import sys

from rllib_ext.cli import main

sys.exit(main())

import sys

from pdgn_jax.cli import main

sys.exit(main())

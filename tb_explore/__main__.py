"""``python -m tb_explore``: the command line."""

import sys

from tb_explore.cli import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

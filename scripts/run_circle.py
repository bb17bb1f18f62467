"""Analyse the paper's arm (or another) along a circle: ``python scripts/run_circle.py --help``."""

import sys

from hydromanip.cli import run_circle_main


def main() -> int:
    """Run the circle analysis with the command-line arguments."""
    return run_circle_main(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())

"""Analyse the paper's arm (or another) along a circle: ``python scripts/run_circle.py --help``."""

import sys


def main() -> int:
    """Run the circle analysis with the command-line arguments."""
    try:
        from hydromanip.cli import run_circle_main
    except KeyboardInterrupt:
        print("run_circle.py: interrupted; earlier results are unchanged", file=sys.stderr)
        return 130
    return run_circle_main(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())

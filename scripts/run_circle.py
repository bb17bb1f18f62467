"""Analyse the paper's arm (or another) along a circle: ``python scripts/run_circle.py --help``."""

import gc
import sys


def main() -> int:
    """Run the circle analysis with the command-line arguments."""
    try:
        from hydromanip.cli import run_circle_main
    except KeyboardInterrupt:
        print("run_circle.py: interrupted; earlier results are unchanged", file=sys.stderr)
        return 130
    code = run_circle_main(sys.argv[1:])
    # The process ends now: exempt every object from the collection Python runs at exit, which
    # would only visit them (~0.3 s, a fifth of the run).
    gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(main())

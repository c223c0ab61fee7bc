"""The painting study: plan, verify and export the UR5e painting a triangle on a moving door.

Same program as ``jaxkin paint`` (see ``jaxkin/studies/paint.py``); run
``python experiments/paint_triangle.py --help`` for the options.
"""

import sys
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from jaxkin.studies.paint import main

    raise SystemExit(main(sys.argv[1:]))

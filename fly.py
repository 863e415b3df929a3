"""fly.py: not built yet (issue 6). Plans come from `python plan.py` (the main job)."""

import sys

if __name__ == "__main__":
    sys.exit("fly.py is not built yet (issue 6); `python plan.py` writes the plan files it will fly")

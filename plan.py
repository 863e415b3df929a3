"""plan.py: not built yet (issue 5). Until it lands, `python scene.py` is the main job."""

import sys

if __name__ == "__main__":
    sys.exit("plan.py is not built yet (issue 5); run `python scene.py` for the geometry stage")

"""fly.py: not built yet (issue 6). Until it lands, `python scene.py` is the main job."""

import sys

if __name__ == "__main__":
    sys.exit("fly.py is not built yet (issue 6); run `python scene.py` for the geometry stage")

"""Sheepdog planner: pure algorithms on numpy arrays (no I/O, no simulator, no server).

image -> particles -> group contour -> Fourier contour -> cohesion -> action tree -> MPC.

Importing the package also sets ``OPENCV_IO_MAX_IMAGE_PIXELS`` (unless the environment
does) as a backstop for a direct ``cv2.imdecode``; OpenCV reads it only when ``cv2`` is
first imported, so it holds only where the planner came first. The cap every decode of
this project relies on is ``planner.image_decode``'s header check, which holds always.
"""

import os

os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(4096 * 4096))

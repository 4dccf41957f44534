"""Sheepdog HTTP planning service (FastAPI).

Importing this package sets ``OPENCV_IO_MAX_IMAGE_PIXELS`` (unless the environment already
does) because OpenCV reads it only once, when ``cv2`` is first imported: any later
``cv2.imdecode`` of an image declaring more pixels fails instead of allocating gigabytes
(NOTES.md: 2.3 GB for a 20000x20000 PNG bomb). The service does not rely on this alone:
:mod:`service.images` checks the pixel count from the header with Pillow before decoding,
which also covers processes where ``cv2`` was imported before this package.
"""

import os

#: Default pixel cap (also ``ServiceSettings.max_image_pixels``): 4096 x 4096.
DEFAULT_MAX_IMAGE_PIXELS = 4096 * 4096

os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(DEFAULT_MAX_IMAGE_PIXELS))

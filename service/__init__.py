"""Sheepdog HTTP planning service (FastAPI).

Images are decoded by ``planner.image_decode.decode_image``, which checks the declared
pixel count from the header before decoding, whatever the import order of ``cv2``.
"""

from planner.image_decode import DEFAULT_MAX_PIXELS

#: Default pixel cap (also ``ServiceSettings.max_image_pixels``): 4096 x 4096.
DEFAULT_MAX_IMAGE_PIXELS = DEFAULT_MAX_PIXELS

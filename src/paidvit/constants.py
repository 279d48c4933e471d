"""Constants of SPEED+ and of the official score, defined once for the whole package.

Values marked *fact* come from the SPEED+ dataset and its official tools (docs/conventions.md
§3, §9).
"""

from __future__ import annotations

# --- Tango keypoints (fact): body frame, metres, docs/conventions.md §3 ---------------
TANGO_KEYPOINTS_M: tuple[tuple[float, float, float], ...] = (
    (-0.37, -0.385, 0.3215),
    (-0.37, 0.385, 0.3215),
    (0.37, 0.385, 0.3215),
    (0.37, -0.385, 0.3215),
    (-0.37, -0.264, 0.0),
    (-0.37, 0.304, 0.0),
    (0.37, 0.304, 0.0),
    (0.37, -0.264, 0.0),
    (-0.5427, 0.4877, 0.2535),
    (0.5427, 0.4877, 0.2591),
    (0.305, -0.579, 0.2515),
)
"""The 11 Tango keypoints: 4 top-panel corners, 4 body-bottom corners, 3 antenna tips."""

# Edges of the Tango wireframe between keypoint indices (for overlays).
TANGO_WIREFRAME_EDGES: tuple[tuple[int, int], ...] = (
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
)

# --- SPEED+ camera (fact), docs/conventions.md §3 -------------------------------------
SPEEDPLUS_IMAGE_SIZE: tuple[int, int] = (1920, 1200)  # (Nu, Nv) = (width, height), pixels
SPEEDPLUS_CAMERA_MATRIX: tuple[tuple[float, float, float], ...] = (
    (2988.5795163815555, 0.0, 960.0),
    (0.0, 2988.3401159176124, 600.0),
    (0.0, 0.0, 1.0),
)
SPEEDPLUS_DIST_COEFFS: tuple[float, ...] = (
    -0.22383016606510672,
    0.51409797089106379,
    -0.00066499611998340662,
    -0.00021404771667484594,
    -0.13124227429077406,
)
"""OpenCV order (k1, k2, p1, p2, k3)."""
SPEEDPLUS_PIXEL_PITCH_M: float = 5.86e-6
SPEEDPLUS_FOCAL_LENGTH_M: tuple[float, float] = (0.017513075965995915, 0.017511673079277208)

# --- Official SPEED+ score thresholds (fact), docs/conventions.md §9 ------------------
TRANSLATION_ERROR_THRESHOLD: float = 2.173e-3
"""Relative translation errors below this are set to 0 (lightbox, sunlamp)."""
ROTATION_ERROR_THRESHOLD_DEG: float = 0.169
"""Rotation errors below this many degrees are set to 0 (lightbox, sunlamp)."""

# --- Domains ---------------------------------------------------------------------------
DOMAINS: tuple[str, ...] = ("synthetic/train", "synthetic/validation", "lightbox", "sunlamp")
HIL_DOMAINS: tuple[str, ...] = ("lightbox", "sunlamp")
SPLIT_ALIASES: dict[str, str] = {"train": "synthetic/train", "validation": "synthetic/validation"}
"""Short names accepted wherever a split or domain is named."""

# --- Dataset validation and crops (choice), paidvit.data -------------------------------
UNIT_QUATERNION_TOLERANCE: float = 1e-3
"""A label quaternion whose norm differs from 1 by more than this is reported as bad."""
MAX_IMAGE_PIXELS: int = 8192 * 8192
"""Largest image (W·H pixels) decoded; a header asking for more is refused before decoding
(a 400 KB PNG can claim 4 GB). SPEED+ images are 1920×1200 = 2.3 M pixels."""
MAX_IMAGE_SIDE_PX: int = 65535
"""Largest image side a ``camera.json`` may give (the JPEG limit)."""
MIN_BOX_SIDE_PX: float = 2.0
"""A target box (clipped to the image) narrower or lower than this is reported as bad."""
MAX_FIELD_TAN: float = 1.0
"""Body points seen further than this off the optical axis (‖(x/z, y/z)‖) are pulled back
to it before distortion when boxes are computed: beyond about 1.7 the SPEED+ distortion
polynomial folds back and would put far-away points inside the image."""

# --- Inference (choice), paidvit.inference --------------------------------------------
MAX_TTA: int = 64
"""Largest test-time rotation ensemble (``--tta K``, ``eval.tta``); K = 64 turns by 5.6°."""
MAX_LOCALIZE_REFINE: int = 10
"""Most refinement steps of the detector-free localisation (``--refine N``,
``eval.localize_refine``); the box stops moving after a few."""

# --- Image statistics of the synthetic generator (choice), paidvit.synth --------------
SATURATED_GREY_LEVEL: int = 250
"""A pixel at or above this grey level (of 255) counts as saturated (JPEG shifts 255 a bit)."""

"""The optional C extension; everything else about the package is in pyproject.toml.

``paidvit.data._jpeg_region`` decodes only the part of a JPEG a crop reads, with
libjpeg-turbo's ``jpeg_crop_scanline``/``jpeg_skip_scanlines`` (docs/data.md). It needs a
C compiler and libjpeg-turbo's headers (Debian/Ubuntu: ``libjpeg-dev``). Where it cannot
be built the install still succeeds and whole images are decoded instead.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "paidvit.data._jpeg_region",
            ["src/paidvit/data/_jpeg_region.c"],
            libraries=["jpeg"],
            optional=True,
        )
    ]
)

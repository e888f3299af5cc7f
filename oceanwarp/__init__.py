"""oceanwarp: an offline FFT ocean renderer on NVIDIA Warp.

Importing this package is cheap: Warp, OpenImageIO, pxr and scikit-image are
imported only by the modules that need them.
"""

__version__ = "0.1.0"

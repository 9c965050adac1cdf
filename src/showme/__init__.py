"""showme: object-agnostic hand-object 3D reconstruction and the SHOWMe benchmark.

Importing the package is cheap: heavy dependencies (torch, trimesh, OpenCV)
are imported by the modules that need them.
"""

__version__ = "0.1.0"

from showme.errors import ShowmeError  # noqa: E402

__all__ = ["ShowmeError", "__version__"]

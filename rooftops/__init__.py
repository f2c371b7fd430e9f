"""rooftops: UAV oblique images to building meshes and their roof planes."""

__version__ = "0.1.0"

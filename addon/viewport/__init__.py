"""The 3D view's Rendered mode."""

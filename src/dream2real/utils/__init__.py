"""Small helpers shared by several stages (I/O, progress, geometry)."""

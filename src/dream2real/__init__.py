"""Dream2Real: zero-shot 3D object rearrangement with vision-language models."""

__version__ = "0.1.0"

"""Simulated world (PyBullet): procedural assets, scenes as data, the Panda, scanning, shuffling."""

"""Sub-commands of the ``dream2real`` CLI, one module each (auto-discovered)."""

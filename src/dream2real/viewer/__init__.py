"""3D views of scans and runs: a rerun recording of the scene model, the candidates and the goal."""

from dream2real.viewer.recording import (
    ViewInputs,
    describe,
    heat_cloud,
    read_run,
    recording_entities,
    run_scan,
    write_recording,
)

__all__ = ["ViewInputs", "describe", "heat_cloud", "read_run", "recording_entities", "run_scan", "write_recording"]

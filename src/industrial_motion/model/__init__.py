"""model stage of industrial_motion (see docs/architecture.md)."""

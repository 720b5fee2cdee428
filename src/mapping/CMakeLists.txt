# Module mapping: see docs/architecture.md.

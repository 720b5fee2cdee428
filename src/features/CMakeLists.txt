# Module features: see docs/architecture.md.

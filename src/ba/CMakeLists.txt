# Module ba: see docs/architecture.md.

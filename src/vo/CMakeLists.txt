# Module vo: see docs/architecture.md.

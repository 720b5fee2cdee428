# Module stereo: see docs/architecture.md.

# Module synth: see docs/architecture.md.

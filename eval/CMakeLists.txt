# Evaluation module.

"""Files: atomic writes, ``.npz`` reading, and the checkpoint format."""

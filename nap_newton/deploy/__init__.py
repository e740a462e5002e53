"""Running a trained NaP controller outside the training stack: ONNX export (export.py) and a standalone player."""

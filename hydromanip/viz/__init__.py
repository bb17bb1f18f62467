"""Visualisation: figures, the 3D scene and the live viewer."""

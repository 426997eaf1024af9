"""Datasets: Blender renders, lens twins, OpenCV calibration and its uncertainty, dataset cards (may import jdr)."""

"""Recorded and built-in human motion: file readers, resampling, retargeting."""

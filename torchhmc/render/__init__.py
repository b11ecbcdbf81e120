"""Synthetic multi-camera sequences: a person unlike the tracker's model, rendered into a rig."""

"""The likelihood cues: silhouette, dual silhouette, skin blobs, and their combination."""

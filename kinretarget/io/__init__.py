"""Readers of motion files: BVH (more formats with the retargeting work)."""

"""Terrain-aware planning and path following (thesis chapter 7): the E*-style navigation function,
path extraction, the metric of terrain classes (MTCN) and the chained-form path-following controller."""

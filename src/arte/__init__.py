"""ARTE: adaptive robot traversability estimation with self-supervised online continual learning.

Implements Yoon et al., "Adaptive Robot Traversability Estimation Based on Self-Supervised Online
Continual Learning in Unstructured Environments" (IEEE RA-L 2024). See docs/design.md for the layout (floors, packages, the flow of data).
"""

__version__ = "0.1.0"

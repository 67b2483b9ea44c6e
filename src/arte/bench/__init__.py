"""Speed benchmarks of the components (`arte bench mapping|learning|cycle`).

Every speed benchmark measures a plain reference in the same process and reports the ratio beside
the absolute figure, because the machines are shared and noisy. The Table III image study that
`arte bench ocl` runs lives in `arte.experiments.ocl`.
"""

"""Benchmarks: speed benchmarks of the components (`arte bench ...`) and, from the learning issue
on, the domain-incremental image benchmark of the paper's Table III.

Every speed benchmark measures a plain reference in the same process and reports the ratio beside
the absolute figure, because the machines are shared and noisy.
"""

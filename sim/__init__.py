"""sim: regularized-Stokeslet simulator of a swimming sperm (SPEC s3).

Dimensionless: flagellum length 1, viscosity 1, beat phase t (2*pi per beat).
Physics only; imports nothing from ``spermtrack``.
"""

"""mindseye.learn: train the affordance, imagery and Q connections offline from logged datasets.

Reads datasets only through :mod:`mindseye.dataset`; never imports a simulator.
"""

if __name__ != "mindseye.learn":  # the folder is reached as mindseye/learn (a symbolic link)
    raise ImportError(f"import this stage as mindseye.learn, not {__name__} (see docs/operations.md, Layout)")

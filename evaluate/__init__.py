"""mindseye.evaluate: the paper's experiments, Rerun recordings and plots."""

if __name__ != "mindseye.evaluate":  # the folder is reached as mindseye/evaluate (a symbolic link)
    raise ImportError(f"import this stage as mindseye.evaluate, not {__name__} (see docs/operations.md, Layout)")

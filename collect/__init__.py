"""mindseye.collect: explore in MuJoCo and log image/action/outcome episodes (MCAP + Parquet).

Only this stage (and evaluate's simulator-in-the-loop runs) imports MuJoCo, and only from its
subpackages: importing ``mindseye.collect`` itself, or its simulator-free controllers
(``control.dmp``, ``control.pibb``), does not. Layout:

* ``sim/``: the scenes (``icub_tool``, ``fetch_sort``) built in one shared arena, registered by name;
* ``control/``: the controllers: DMPs and PI^BB (experiment 1), IK actions with mink (experiment 2);
* ``experiments/``: what is explored in each scene (infants; robots), registered by scene name;
* ``run``: the stage's entry point; ``bench``: ``mindseye bench``.
"""

if __name__ != "mindseye.collect":  # the folder is reached as mindseye/collect (a symbolic link)
    raise ImportError(f"import this stage as mindseye.collect, not {__name__} (see docs/operations.md, Layout)")

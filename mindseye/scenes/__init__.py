"""The two worlds' figures read off logged evidence, and the geometry they share (no simulator).

* :mod:`.icub_figures`: what an infant's skills make possible (experiment 1's world, "possible");
* :mod:`.fetch_figures`: the Fetch world's figures and what its test tasks allowed (experiment 2);
* :mod:`.geometry`: distances between the iCub's tool, hand and toy shapes.
"""

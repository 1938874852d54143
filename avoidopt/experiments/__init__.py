"""Experiments on top of the library: benchmarks and the paper's reproductions.

``avoidopt bench`` and ``avoidopt reproduce`` run them; nothing in the library imports them.
"""
